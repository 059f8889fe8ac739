//! The `bench-metrics` episode format: one JSON object per line,
//!
//! ```text
//! {"id": "...", "split": "seen"|"unseen_map"|"unseen_object",
//!  "gt_path": [[x,y,z],...], "target": [x,y,z], "path": [[x,y,z],...],
//!  "stopped": bool, "collided": bool}
//! ```
//! Every malformed line is an error naming its 1-based line number and the
//! field (`gt_path[3][1]`); unknown fields are ignored; blank lines carry no
//! episode and are skipped; a repeated id is an error.

use std::collections::HashMap;
use std::io::BufRead;

use nalgebra::Point3;
use serde_json::{Map, Value, json};

use crate::episode::{Episode, Split};
use crate::error::{MetricsError, Result};

fn field_err(line: usize, field: impl Into<String>, reason: impl Into<String>) -> MetricsError {
    MetricsError::Field {
        line,
        field: field.into(),
        reason: reason.into(),
    }
}

fn get<'a>(obj: &'a Map<String, Value>, line: usize, key: &str) -> Result<&'a Value> {
    obj.get(key).ok_or_else(|| field_err(line, key, "missing"))
}

fn point(v: &Value, line: usize, name: &str) -> Result<Point3<f64>> {
    let arr = v
        .as_array()
        .ok_or_else(|| field_err(line, name, format!("expected [x, y, z], got {}", kind(v))))?;
    if arr.len() != 3 {
        return Err(field_err(
            line,
            name,
            format!("expected 3 coordinates, got {}", arr.len()),
        ));
    }
    let mut c = [0.0; 3];
    for (i, (slot, x)) in c.iter_mut().zip(arr).enumerate() {
        let f = x.as_f64().ok_or_else(|| {
            field_err(
                line,
                format!("{name}[{i}]"),
                format!("expected a number, got {}", kind(x)),
            )
        })?;
        if !f.is_finite() {
            return Err(field_err(line, format!("{name}[{i}]"), "not finite"));
        }
        *slot = f;
    }
    Ok(Point3::new(c[0], c[1], c[2]))
}

fn path(obj: &Map<String, Value>, line: usize, key: &str) -> Result<Vec<Point3<f64>>> {
    let v = get(obj, line, key)?;
    let arr = v.as_array().ok_or_else(|| {
        field_err(
            line,
            key,
            format!("expected a list of [x, y, z], got {}", kind(v)),
        )
    })?;
    if arr.is_empty() {
        return Err(field_err(
            line,
            key,
            "empty: at least one position is required",
        ));
    }
    arr.iter()
        .enumerate()
        .map(|(i, p)| point(p, line, &format!("{key}[{i}]")))
        .collect()
}

fn boolean(obj: &Map<String, Value>, line: usize, key: &str) -> Result<bool> {
    let v = get(obj, line, key)?;
    v.as_bool().ok_or_else(|| {
        field_err(
            line,
            key,
            format!("expected true or false, got {}", kind(v)),
        )
    })
}

fn kind(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "a list",
        Value::Object(_) => "an object",
    }
}

/// Parses one line (1-based number `line`, for errors).
pub fn parse_episode(text: &str, line: usize) -> Result<Episode> {
    let value: Value = crate::parse_json_strict(text).map_err(|e| MetricsError::Json {
        line,
        message: e.to_string(),
    })?;
    let obj = value.as_object().ok_or_else(|| {
        field_err(
            line,
            "<line>",
            format!("expected an object, got {}", kind(&value)),
        )
    })?;
    let id = get(obj, line, "id")?;
    let id = id
        .as_str()
        .ok_or_else(|| field_err(line, "id", format!("expected a string, got {}", kind(id))))?
        .to_owned();
    let split = get(obj, line, "split")?;
    let split = split.as_str().and_then(Split::from_name).ok_or_else(|| {
        field_err(
            line,
            "split",
            format!("expected \"seen\", \"unseen_map\" or \"unseen_object\", got {split}"),
        )
    })?;
    Ok(Episode {
        id,
        split,
        gt_path: path(obj, line, "gt_path")?,
        target: point(get(obj, line, "target")?, line, "target")?,
        path: path(obj, line, "path")?,
        stopped: boolean(obj, line, "stopped")?,
        collided: boolean(obj, line, "collided")?,
    })
}

/// Reads every episode of a JSONL stream, with the 1-based line number of
/// each; stops at the first bad line, repeated id, or line longer than
/// [`MAX_JSON_BYTES`](crate::MAX_JSON_BYTES).
pub fn read_episodes(reader: impl BufRead) -> Result<Vec<(usize, Episode)>> {
    let mut out = Vec::new();
    let mut seen: HashMap<String, usize> = HashMap::new();
    for (i, text) in crate::bounded_lines(reader, crate::MAX_JSON_BYTES).enumerate() {
        let line = i + 1;
        let text = text.map_err(|e| MetricsError::Io {
            line,
            message: e.to_string(),
        })?;
        if text.trim().is_empty() {
            continue;
        }
        let ep = parse_episode(&text, line)?;
        if let Some(&first_line) = seen.get(&ep.id) {
            return Err(MetricsError::DuplicateId {
                line,
                id: ep.id,
                first_line,
            });
        }
        seen.insert(ep.id.clone(), line);
        out.push((line, ep));
    }
    Ok(out)
}

/// The JSON object of one episode in this format (one line, no newline).
pub fn episode_to_json(ep: &Episode) -> Value {
    let pts = |v: &[Point3<f64>]| v.iter().map(|p| json!([p.x, p.y, p.z])).collect::<Vec<_>>();
    json!({
        "id": ep.id,
        "split": ep.split.as_str(),
        "gt_path": pts(&ep.gt_path),
        "target": [ep.target.x, ep.target.y, ep.target.z],
        "path": pts(&ep.path),
        "stopped": ep.stopped,
        "collided": ep.collided,
    })
}

/// Writes `episodes` to `writer`, one [`episode_to_json`] line each (the
/// format [`read_episodes`] reads), and flushes it.
pub fn write_episodes<'a>(
    mut writer: impl std::io::Write,
    episodes: impl IntoIterator<Item = &'a Episode>,
) -> std::io::Result<()> {
    for e in episodes {
        writeln!(writer, "{}", episode_to_json(e))?;
    }
    writer.flush()
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"{"id":"a","split":"unseen_map","gt_path":[[0,0,0],[10,0,0]],"target":[10,0,0],"path":[[0,0,0],[9,0,0]],"stopped":true,"collided":false,"extra":1}"#;

    #[test]
    fn round_trips() {
        let ep = parse_episode(GOOD, 1).expect("valid");
        assert_eq!(ep.split, Split::UnseenMap);
        assert_eq!(ep.path[1], Point3::new(9.0, 0.0, 0.0));
        let again = parse_episode(&episode_to_json(&ep).to_string(), 1).expect("valid");
        assert_eq!(ep, again);
    }

    #[test]
    fn written_episodes_read_back_in_order() {
        let a = parse_episode(GOOD, 1).expect("valid");
        let b = Episode {
            id: "b".into(),
            ..a.clone()
        };
        let mut buf = Vec::new();
        write_episodes(&mut buf, [&a, &b]).expect("write");
        let back = read_episodes(std::io::Cursor::new(buf)).expect("read");
        assert_eq!(back, vec![(1, a), (2, b)]);
    }

    #[test]
    fn errors_name_line_and_field() {
        let cases = [
            (
                GOOD.replace("\"target\":[10,0,0]", "\"target\":[10,0]"),
                "target",
            ),
            (GOOD.replace("[9,0,0]", "[9,\"x\",0]"), "path[1][1]"),
            (GOOD.replace("\"stopped\":true", "\"stopped\":1"), "stopped"),
            (GOOD.replace("unseen_map", "train"), "split"),
            (
                GOOD.replace("\"gt_path\":[[0,0,0],[10,0,0]]", "\"gt_path\":[]"),
                "gt_path",
            ),
            (GOOD.replace("\"collided\":false,", ""), "collided"),
        ];
        for (text, field) in cases {
            match parse_episode(&text, 7) {
                Err(MetricsError::Field {
                    line: 7, field: f, ..
                }) => assert_eq!(f, field),
                other => panic!("expected a Field error on {field}, got {other:?}"),
            }
        }
        assert!(matches!(
            parse_episode("{", 3),
            Err(MetricsError::Json { line: 3, .. })
        ));
        assert!(matches!(
            parse_episode(&GOOD.replace("[9,0,0]", "[9,1e999,0]"), 2),
            Err(MetricsError::Json { line: 2, .. } | MetricsError::Field { line: 2, .. })
        ));
    }

    #[test]
    fn duplicate_ids_and_blank_lines() {
        let text = format!("{GOOD}\n\n{GOOD}\n");
        assert_eq!(
            read_episodes(text.as_bytes()),
            Err(MetricsError::DuplicateId {
                line: 3,
                id: "a".into(),
                first_line: 1
            })
        );
        let text = format!("\n{GOOD}\n   \n");
        let eps = read_episodes(text.as_bytes()).expect("valid");
        assert_eq!(eps.len(), 1);
        assert_eq!(eps[0].0, 2);
    }
}
