//! Reader for TravelUAV's per-trajectory layout (OpenUAV benchmark):
//!
//! ```text
//! <scene>/<trajectory>/merged_data.json   trajectory_raw: [{position: [x,y,z], orientation: [x,y,z,w]}, ...]
//!                                          conversations: [{from: "human", value: <instruction>}, ...]
//! <scene>/<trajectory>/mark.json          object_name, target: {position: [x,y,z]}
//! <scene>/<trajectory>/frontcamera/*.png  one image per trajectory_raw frame, sorted by name
//!                      rearcamera/ leftcamera/ rightcamera/ downcamera/
//! ```
//! AirSim poses are NED (x north, y east, z down). They are converted
//! explicitly to this workspace's right-handed z-up frame as
//! `(x, y, z) -> (x, -y, -z)` (x north, y west, z up), and yaw as
//! `yaw = -yaw_ned`, so a positive yaw still turns left. Depth folders are not
//! read (their naming differs across releases).

use std::path::{Path, PathBuf};

use forefly_metrics::Split;
use serde_json::Value;

use crate::episode::{
    EPISODE_FORMAT, EpisodeData, EpisodeMeta, MapRecord, PoseRecord, TargetRecord, read_json,
};
use crate::error::{DataError, Result, field, io};
use crate::frames::Frames;
use crate::frames::MAX_IMAGE_SIDE;

/// The camera folders, in [`crate::VIEWS`] order.
pub const CAMERA_FOLDERS: [&str; 5] = [
    "frontcamera",
    "rearcamera",
    "leftcamera",
    "rightcamera",
    "downcamera",
];

fn vec_n<const N: usize>(v: Option<&Value>, path: &Path, name: &str) -> Result<[f64; N]> {
    let arr = v
        .and_then(Value::as_array)
        .ok_or_else(|| field(path, name, format!("expected a list of {N} numbers")))?;
    if arr.len() != N {
        return Err(field(
            path,
            name,
            format!("expected {N} numbers, got {}", arr.len()),
        ));
    }
    let mut out = [0.0; N];
    for (k, (slot, x)) in out.iter_mut().zip(arr).enumerate() {
        let f = x.as_f64().ok_or_else(|| {
            field(
                path,
                format!("{name}[{k}]"),
                format!("expected a number, got {x}"),
            )
        })?;
        if !f.is_finite() {
            return Err(field(
                path,
                format!("{name}[{k}]"),
                format!("not finite ({f})"),
            ));
        }
        *slot = f;
    }
    Ok(out)
}

/// NED position to the z-up frame.
pub fn ned_to_zup(p: [f64; 3]) -> [f64; 3] {
    [p[0], -p[1], -p[2]]
}

/// Yaw (z-up frame, radians) of an AirSim NED orientation quaternion `[x, y, z, w]`.
pub fn ned_quaternion_yaw(q: [f64; 4]) -> f64 {
    let [x, y, z, w] = q;
    let yaw_ned = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
    -yaw_ned
}

fn sorted_pngs(dir: &Path) -> Result<Vec<PathBuf>> {
    let entries = std::fs::read_dir(dir).map_err(io(dir))?;
    let mut files = Vec::new();
    for e in entries {
        let p = e.map_err(io(dir))?.path();
        if p.extension()
            .and_then(|x| x.to_str())
            .is_some_and(|x| x.eq_ignore_ascii_case("png"))
        {
            files.push(p);
        }
    }
    files.sort();
    Ok(files)
}

/// Decodes a PNG to 8-bit RGB (grey and alpha are converted); a side over
/// [`MAX_IMAGE_SIDE`] is refused from the header, before decoding.
pub fn decode_png_rgb(path: &Path) -> Result<(usize, usize, Vec<u8>)> {
    let bad = |reason: String| DataError::Image {
        path: path.to_path_buf(),
        reason,
    };
    let (file, _) = forefly_metrics::open_regular(path).map_err(io(path))?;
    let mut dec = png::Decoder::new(std::io::BufReader::new(file));
    dec.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = dec.read_info().map_err(|e| bad(e.to_string()))?;
    // The header's size is checked before the pixel buffer is allocated: a
    // 60-byte file may declare 1e6 x 1e6 pixels.
    let (w, h) = (reader.info().width, reader.info().height);
    if w as usize > MAX_IMAGE_SIDE || h as usize > MAX_IMAGE_SIDE {
        return Err(bad(format!(
            "{w}x{h} pixels exceed the bound of {MAX_IMAGE_SIDE} per side (docs/limits.md)"
        )));
    }
    let size = reader
        .output_buffer_size()
        .ok_or_else(|| bad("image too large".into()))?;
    let mut buf = vec![0; size];
    let info = reader
        .next_frame(&mut buf)
        .map_err(|e| bad(e.to_string()))?;
    let (w, h) = (info.width as usize, info.height as usize);
    let px = &buf[..info.buffer_size()];
    let rgb: Vec<u8> = match info.color_type {
        png::ColorType::Rgb => px.to_vec(),
        png::ColorType::Rgba => px
            .chunks_exact(4)
            .flat_map(|c| [c[0], c[1], c[2]])
            .collect(),
        png::ColorType::Grayscale => px.iter().flat_map(|&g| [g, g, g]).collect(),
        png::ColorType::GrayscaleAlpha => px
            .chunks_exact(2)
            .flat_map(|c| [c[0], c[0], c[0]])
            .collect(),
        png::ColorType::Indexed => return Err(bad("indexed colour was not expanded".into())),
    };
    Ok((w, h, rgb))
}

/// Reads one TravelUAV trajectory folder as an episode of `split`.
pub fn read_traveluav(dir: &Path, split: Split) -> Result<EpisodeData> {
    let merged_path = dir.join("merged_data.json");
    let merged = read_json(&merged_path)?;
    let (key, states) = ["trajectory_raw", "trajectory_raw_detailed"]
        .iter()
        .find_map(|k| merged.get(*k).map(|v| (*k, v)))
        .ok_or_else(|| field(&merged_path, "trajectory_raw", "missing"))?;
    let states = states
        .as_array()
        .ok_or_else(|| field(&merged_path, key, "expected a list of states"))?;
    if states.is_empty() {
        return Err(DataError::EmptyTrajectory {
            path: merged_path,
            field: key.into(),
        });
    }
    let mut poses = Vec::with_capacity(states.len());
    for (i, s) in states.iter().enumerate() {
        let p = vec_n::<3>(
            s.get("position"),
            &merged_path,
            &format!("{key}[{i}].position"),
        )?;
        let q = vec_n::<4>(
            s.get("orientation"),
            &merged_path,
            &format!("{key}[{i}].orientation"),
        )?;
        // A quaternion far from unit length (all zeros, say) has no
        // orientation: its yaw would read as 0 instead of an error.
        let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !(0.5..=1.5).contains(&norm) {
            return Err(field(
                &merged_path,
                format!("{key}[{i}].orientation"),
                format!("not a unit quaternion (norm {norm})"),
            ));
        }
        poses.push(PoseRecord {
            position: ned_to_zup(p),
            yaw_rad: ned_quaternion_yaw(q),
        });
    }
    let conv = merged
        .get("conversations")
        .and_then(Value::as_array)
        .ok_or_else(|| field(&merged_path, "conversations", "missing or not a list"))?;
    // The instruction is the human turn; a file without one has none (the
    // model's replies are not instructions).
    let turn = conv
        .iter()
        .position(|c| c.get("from").and_then(Value::as_str) == Some("human"))
        .ok_or_else(|| {
            field(
                &merged_path,
                "conversations",
                "no turn from \"human\" (the instruction)",
            )
        })?;
    let instruction = conv
        .get(turn)
        .and_then(|c| c.get("value"))
        .and_then(Value::as_str)
        .ok_or_else(|| {
            field(
                &merged_path,
                format!("conversations[{turn}].value"),
                "missing or not a string",
            )
        })?
        .trim()
        .to_owned();

    let mark_path = dir.join("mark.json");
    let mark = read_json(&mark_path)?;
    let target = vec_n::<3>(
        mark.get("target").and_then(|t| t.get("position")),
        &mark_path,
        "target.position",
    )?;
    let object = mark
        .get("object_name")
        .and_then(Value::as_str)
        .ok_or_else(|| field(&mark_path, "object_name", "missing or not a string"))?;

    let t_len = poses.len();
    let mut size: Option<(usize, usize, PathBuf)> = None;
    let mut per_view: Vec<Vec<Vec<u8>>> = Vec::with_capacity(CAMERA_FOLDERS.len());
    for folder in CAMERA_FOLDERS {
        let vdir = dir.join(folder);
        let files = sorted_pngs(&vdir)?;
        if files.len() != t_len {
            return Err(DataError::FrameCount {
                path: vdir,
                expected: t_len,
                got: files.len(),
            });
        }
        let mut images = Vec::with_capacity(t_len);
        for f in files {
            let (w, h, rgb) = decode_png_rgb(&f)?;
            match &size {
                None => size = Some((w, h, f.clone())),
                Some((w0, h0, first)) if (w, h) != (*w0, *h0) => {
                    return Err(DataError::Image {
                        path: f,
                        reason: format!("{w}x{h}, but {} is {w0}x{h0}", first.display()),
                    });
                }
                Some(_) => {}
            }
            images.push(rgb);
        }
        per_view.push(images);
    }
    let (width, height, _) = size.ok_or_else(|| DataError::Missing {
        path: dir.join(CAMERA_FOLDERS[0]),
    })?;
    let mut rgb = Vec::with_capacity(t_len * 5 * width * height * 3);
    for t in 0..t_len {
        for view in &per_view {
            rgb.extend_from_slice(&view[t]);
        }
    }
    let name = |p: &Path| {
        p.file_name()
            .and_then(|n| n.to_str())
            .unwrap_or("")
            .to_owned()
    };
    let meta = EpisodeMeta {
        format: EPISODE_FORMAT.into(),
        id: name(dir),
        split: split.as_str().into(),
        map: MapRecord {
            name: dir.parent().map(name).unwrap_or_default(),
            seed: None,
        },
        instruction,
        target: TargetRecord {
            position: ned_to_zup(target),
            description: object.to_owned(),
            category: object.to_owned(),
        },
        poses,
        width,
        height,
    };
    meta.validate(&merged_path)?;
    let frames = Frames {
        steps: t_len,
        height,
        width,
        rgb,
        depth: None,
        semantic: None,
    };
    frames.check(dir, &meta)?;
    Ok(EpisodeData { meta, frames })
}
