//! Reading input files within bounds (docs/limits.md): only regular files
//! (a FIFO would block, a device never ends), never more bytes than a bound
//! given before the first allocation, JSON lines of bounded length, JSON
//! objects without repeated keys, and a memory budget that sizes models
//! and weight files are checked against before they are allocated.
//!
//! Every function returns a plain [`std::io::Error`] (kind `InvalidInput` or
//! `InvalidData` for a refusal), for the caller's own error type to name the
//! path.

use std::io::{BufRead, Read};
use std::path::Path;

use serde::de::{Deserialize, Deserializer, Error as _, MapAccess, SeqAccess, Visitor};
use serde_json::{Map, Value};

/// The largest JSON document read: one file (trajectory, `episode.json`,
/// `config.json`, TravelUAV `merged_data.json`) or one JSONL line, 64 MiB.
/// Parsed as a tree it takes at most about 16x its size.
pub const MAX_JSON_BYTES: u64 = 64 << 20;

/// The largest binary file read into memory (a frames or weights file)
/// whatever the machine, 16 GiB; [`memory_budget`] usually binds first.
pub const MAX_BINARY_BYTES: u64 = 16 << 30;

fn refuse(kind: std::io::ErrorKind, message: String) -> std::io::Error {
    std::io::Error::new(kind, message)
}

/// Opens `path` for reading if it is a regular file (symlinks followed, as
/// Hugging Face caches use them); a FIFO, device, socket or folder is
/// refused before it is opened, so reading it can neither block nor run
/// forever. Returns the file and its length in bytes.
pub fn open_regular(path: &Path) -> std::io::Result<(std::fs::File, u64)> {
    let meta = std::fs::metadata(path)?;
    if !meta.is_file() {
        let what = if meta.is_dir() {
            "a folder"
        } else {
            "a FIFO, device or socket"
        };
        return Err(refuse(
            std::io::ErrorKind::InvalidInput,
            format!("not a regular file ({what}); only regular files are read as data"),
        ));
    }
    Ok((std::fs::File::open(path)?, meta.len()))
}

/// Reads the whole of the regular file `path` if it holds at most
/// `max_bytes`; a larger file is refused before anything is allocated for
/// it, and a file that grows while read is cut off and refused.
pub fn read_regular(path: &Path, max_bytes: u64) -> std::io::Result<Vec<u8>> {
    let (file, len) = open_regular(path)?;
    let too_large = |len: u64| {
        refuse(
            std::io::ErrorKind::InvalidData,
            format!("{len} bytes exceed the bound of {max_bytes} bytes (docs/limits.md)"),
        )
    };
    if len > max_bytes {
        return Err(too_large(len));
    }
    let mut bytes = Vec::with_capacity(usize::try_from(len).unwrap_or(0));
    file.take(max_bytes.saturating_add(1))
        .read_to_end(&mut bytes)?;
    if bytes.len() as u64 > max_bytes {
        return Err(too_large(bytes.len() as u64));
    }
    Ok(bytes)
}

/// [`read_regular`] of a binary file (frames, weights) within
/// [`MAX_BINARY_BYTES`] and half the [`memory_budget`] (decoding it takes
/// about as much again).
pub fn read_regular_binary(path: &Path) -> std::io::Result<Vec<u8>> {
    let bound = memory_budget().map_or(MAX_BINARY_BYTES, |b| (b / 2).min(MAX_BINARY_BYTES));
    read_regular(path, bound)
}

/// [`read_regular`] of UTF-8 text of at most [`MAX_JSON_BYTES`].
pub fn read_regular_text(path: &Path) -> std::io::Result<String> {
    String::from_utf8(read_regular(path, MAX_JSON_BYTES)?).map_err(|e| {
        refuse(
            std::io::ErrorKind::InvalidData,
            format!("not UTF-8 text (byte {})", e.utf8_error().valid_up_to()),
        )
    })
}

/// The lines of `reader` (without their `\n` or `\r\n`), each of at most
/// `max_bytes`: a longer line is an error as soon as its first
/// `max_bytes + 1` bytes are read, so an endless line (`/dev/zero`) costs
/// a bounded buffer.
pub fn bounded_lines<R: BufRead>(
    reader: R,
    max_bytes: u64,
) -> impl Iterator<Item = std::io::Result<String>> {
    let mut reader = reader;
    let mut done = false;
    std::iter::from_fn(move || {
        if done {
            return None;
        }
        let mut buf = Vec::new();
        let read = (&mut reader)
            .take(max_bytes.saturating_add(1))
            .read_until(b'\n', &mut buf);
        let n = match read {
            Ok(0) => return None,
            Ok(n) => n,
            Err(e) => {
                done = true;
                return Some(Err(e));
            }
        };
        if buf.last() == Some(&b'\n') {
            buf.pop();
            if buf.last() == Some(&b'\r') {
                buf.pop();
            }
        } else if n as u64 > max_bytes {
            done = true;
            return Some(Err(refuse(
                std::io::ErrorKind::InvalidData,
                format!("line longer than the bound of {max_bytes} bytes (docs/limits.md)"),
            )));
        }
        Some(String::from_utf8(buf).map_err(|e| {
            done = true;
            refuse(
                std::io::ErrorKind::InvalidData,
                format!(
                    "not UTF-8 text (byte {} of the line)",
                    e.utf8_error().valid_up_to()
                ),
            )
        }))
    })
}

/// Parses JSON as [`serde_json::from_str`] does, except that an object
/// with a repeated key is an error naming the key (serde_json keeps the
/// last value, so `{"positions": A, "positions": B}` would silently lose A).
pub fn parse_json_strict(text: &str) -> serde_json::Result<Value> {
    let StrictValue(v) = serde_json::from_str(text)?;
    Ok(v)
}

/// A [`Value`] whose objects may not repeat a key.
struct StrictValue(Value);

impl<'de> Deserialize<'de> for StrictValue {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        d.deserialize_any(StrictVisitor)
    }
}

struct StrictVisitor;

impl<'de> Visitor<'de> for StrictVisitor {
    type Value = StrictValue;

    fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("a JSON value")
    }
    fn visit_bool<E>(self, v: bool) -> std::result::Result<StrictValue, E> {
        Ok(StrictValue(Value::Bool(v)))
    }
    fn visit_i64<E>(self, v: i64) -> std::result::Result<StrictValue, E> {
        Ok(StrictValue(v.into()))
    }
    fn visit_u64<E>(self, v: u64) -> std::result::Result<StrictValue, E> {
        Ok(StrictValue(v.into()))
    }
    fn visit_f64<E>(self, v: f64) -> std::result::Result<StrictValue, E> {
        Ok(StrictValue(v.into()))
    }
    fn visit_str<E>(self, v: &str) -> std::result::Result<StrictValue, E> {
        Ok(StrictValue(Value::String(v.to_owned())))
    }
    fn visit_string<E>(self, v: String) -> std::result::Result<StrictValue, E> {
        Ok(StrictValue(Value::String(v)))
    }
    fn visit_unit<E>(self) -> std::result::Result<StrictValue, E> {
        Ok(StrictValue(Value::Null))
    }
    fn visit_none<E>(self) -> std::result::Result<StrictValue, E> {
        Ok(StrictValue(Value::Null))
    }
    fn visit_seq<A: SeqAccess<'de>>(
        self,
        mut seq: A,
    ) -> std::result::Result<StrictValue, A::Error> {
        let mut out = Vec::new();
        while let Some(StrictValue(v)) = seq.next_element()? {
            out.push(v);
        }
        Ok(StrictValue(Value::Array(out)))
    }
    fn visit_map<A: MapAccess<'de>>(
        self,
        mut map: A,
    ) -> std::result::Result<StrictValue, A::Error> {
        let mut out = Map::new();
        while let Some(key) = map.next_key::<String>()? {
            if out.contains_key(&key) {
                return Err(A::Error::custom(format!("duplicate key `{key}`")));
            }
            let StrictValue(v) = map.next_value()?;
            out.insert(key, v);
        }
        Ok(StrictValue(Value::Object(out)))
    }
}

/// The first key of `given` (recursively, objects only) that `reference`
/// does not have, as a dotted path (`llm.n_layerz`): a configuration's
/// misspelt field is an error instead of a silently used default.
/// `reference` is a complete configuration serialised to JSON.
pub fn unknown_key(given: &Value, reference: &Value) -> Option<String> {
    let (Value::Object(g), Value::Object(r)) = (given, reference) else {
        return None;
    };
    g.iter().find_map(|(k, v)| match r.get(k) {
        None => Some(k.clone()),
        Some(rv) => unknown_key(v, rv).map(|inner| format!("{k}.{inner}")),
    })
}

/// Bytes this process may still allocate: the smaller of the machine's
/// available memory (`MemAvailable`) and what the address-space limit
/// (`ulimit -v`) leaves above the process's current size; `None` where
/// neither is known (not Linux). Model configurations and weight files are
/// checked against it before anything is allocated.
pub fn memory_budget() -> Option<u64> {
    let field = |text: &str, name: &str| -> Option<u64> {
        let line = text.lines().find(|l| l.starts_with(name))?;
        let kb: u64 = line[name.len()..].split_whitespace().next()?.parse().ok()?;
        Some(kb.saturating_mul(1024))
    };
    let available = std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|t| field(&t, "MemAvailable:"));
    let limit = std::fs::read_to_string("/proc/self/limits")
        .ok()
        .and_then(|t| {
            let line = t.lines().find(|l| l.starts_with("Max address space"))?;
            line["Max address space".len()..]
                .split_whitespace()
                .next()?
                .parse::<u64>()
                .ok()
        });
    let used = std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|t| field(&t, "VmSize:"))
        .unwrap_or(0);
    let headroom = limit.map(|l| l.saturating_sub(used));
    match (available, headroom) {
        (Some(a), Some(h)) => Some(a.min(h)),
        (a, h) => a.or(h),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> forefly_testkit::files::Scratch {
        forefly_testkit::files::Scratch::dir("files").within(name)
    }

    #[test]
    fn reads_regular_files_within_the_bound_only() {
        let f = scratch("ten.bin");
        std::fs::write(&f, [7u8; 10]).expect("write");
        assert_eq!(read_regular(&f, 10).expect("fits"), vec![7u8; 10]);
        let err = read_regular(&f, 9).expect_err("too large");
        assert_eq!(err.kind(), std::io::ErrorKind::InvalidData);
        assert!(
            err.to_string().contains("exceed the bound of 9 bytes"),
            "{err}"
        );
        let dir = f.parent().expect("parent");
        let err = read_regular(dir, 100).expect_err("a folder");
        assert!(
            err.to_string().contains("not a regular file (a folder)"),
            "{err}"
        );
        let err = read_regular(Path::new("/dev/zero"), 100).expect_err("a device");
        assert!(err.to_string().contains("FIFO, device or socket"), "{err}");
        std::fs::write(&f, [0xff, 0xfe]).expect("write");
        let err = read_regular_text(&f).expect_err("not UTF-8");
        assert!(err.to_string().contains("not UTF-8"), "{err}");
    }

    #[test]
    fn lines_are_bounded_and_split_as_lines_does() {
        let text = "ab\r\ncd\n\nefg";
        let lines: Vec<String> = bounded_lines(text.as_bytes(), 3)
            .collect::<std::io::Result<_>>()
            .expect("within the bound");
        assert_eq!(lines, ["ab", "cd", "", "efg"]);
        let mut it = bounded_lines("abcd\nx".as_bytes(), 3);
        let err = it.next().expect("one item").expect_err("too long");
        assert!(
            err.to_string().contains("longer than the bound of 3 bytes"),
            "{err}"
        );
        assert!(it.next().is_none(), "stops after the error");
        // An endless line costs the bound, not the machine.
        let zero = std::io::BufReader::new(std::io::repeat(0).take(1 << 30));
        let err = bounded_lines(zero, 1 << 10)
            .next()
            .expect("one item")
            .expect_err("endless");
        assert_eq!(err.kind(), std::io::ErrorKind::InvalidData);
    }

    #[test]
    fn repeated_keys_are_errors_at_any_depth() {
        let v = parse_json_strict(r#"{"a": [1, -2, 2.5, "s", null, true], "b": {"c": 1}}"#)
            .expect("valid");
        assert_eq!(
            v,
            serde_json::json!({"a": [1, -2, 2.5, "s", null, true], "b": {"c": 1}})
        );
        for text in [
            r#"{"positions": [[0,0,0]], "positions": [[1,1,1]]}"#,
            r#"[{"x": {"y": 1, "y": 2}}]"#,
        ] {
            let err = parse_json_strict(text).expect_err("duplicate");
            assert!(err.to_string().contains("duplicate key"), "{err}");
        }
        assert!(parse_json_strict("[1,").is_err());
    }

    #[test]
    fn unknown_keys_are_named_with_their_path() {
        let reference = serde_json::json!({"a": 1, "llm": {"n_layers": 2}});
        assert_eq!(unknown_key(&serde_json::json!({"a": 3}), &reference), None);
        assert_eq!(
            unknown_key(&serde_json::json!({"llm": {"n_layerz": 2}}), &reference),
            Some("llm.n_layerz".into())
        );
        assert_eq!(
            unknown_key(&serde_json::json!({"b": 1}), &reference),
            Some("b".into())
        );
    }

    #[test]
    fn the_budget_is_known_on_linux() {
        if cfg!(target_os = "linux") {
            let b = memory_budget().expect("linux reports its memory");
            assert!(b > 1 << 20, "{b}");
        }
    }
}
