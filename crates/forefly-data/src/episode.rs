//! The episode format on disk (`datasets/README.md`): one folder per episode
//! with `episode.json` (metadata, poses) and `frames.safetensors` (all images
//! of all steps and views as `u8` tensors).
//!
//! One packed tensor file per episode rather than `5 T` PNG files: reading an
//! episode is one file open and a copy (no PNG decoding, no directory walk),
//! which is what a training loop that caches features wants, and safetensors is
//! readable from Python (`safetensors.numpy.load_file`) as well.

use std::path::Path;

use forefly_metrics::Split;
use nalgebra::Point3;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::error::{DataError, Result, create, field, io};
use crate::frames::{Frames, MAX_IMAGE_SIDE, VIEWS};

/// The format tag of `episode.json`.
pub const EPISODE_FORMAT: &str = "forefly-episode/1";

/// A pose: position in metres (world frame, `z` up) and yaw in radians
/// (counter-clockwise from `+x`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseRecord {
    /// Position, metres.
    pub position: [f64; 3],
    /// Yaw, radians.
    pub yaw_rad: f64,
}

impl PoseRecord {
    /// The position as a point.
    pub fn point(&self) -> Point3<f64> {
        Point3::from(self.position)
    }
}

/// The target of an episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TargetRecord {
    /// Centre of the target object, metres.
    pub position: [f64; 3],
    /// `"red car"`.
    pub description: String,
    /// `"car"`.
    pub category: String,
}

/// Which world an episode was recorded in.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct MapRecord {
    /// Map name (`"builtin-0003"`, or a TravelUAV scene name).
    pub name: String,
    /// Generation seed of a built-in map.
    pub seed: Option<u64>,
}

/// `episode.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeMeta {
    /// Always [`EPISODE_FORMAT`].
    pub format: String,
    /// Unique id.
    pub id: String,
    /// `seen`, `unseen_map` or `unseen_object`.
    pub split: String,
    /// The map.
    pub map: MapRecord,
    /// The instruction.
    pub instruction: String,
    /// The target.
    pub target: TargetRecord,
    /// One pose per step, start first.
    pub poses: Vec<PoseRecord>,
    /// Image width, pixels.
    pub width: usize,
    /// Image height, pixels.
    pub height: usize,
}

/// A whole episode: metadata and frames.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeData {
    /// Metadata and poses.
    pub meta: EpisodeMeta,
    /// `[T, 5, H, W, 3]` RGB and optional depth and semantics.
    pub frames: Frames,
}

impl EpisodeData {
    /// Number of steps `T`.
    pub fn len(&self) -> usize {
        self.meta.poses.len()
    }

    /// Whether the episode has no step (never true for a validated one).
    pub fn is_empty(&self) -> bool {
        self.meta.poses.is_empty()
    }

    /// The split, parsed.
    pub fn split(&self) -> Split {
        Split::from_name(&self.meta.split).unwrap_or(Split::Seen)
    }

    /// Positions of every step, metres.
    pub fn positions(&self) -> Vec<Point3<f64>> {
        self.meta.poses.iter().map(PoseRecord::point).collect()
    }
}

impl EpisodeMeta {
    /// Checks every field: format, split, non-empty finite poses, finite
    /// target, image size.
    pub fn validate(&self, path: &Path) -> Result<Split> {
        if self.format != EPISODE_FORMAT {
            return Err(field(
                path,
                "format",
                format!("expected {EPISODE_FORMAT:?}, got {:?}", self.format),
            ));
        }
        let split = Split::from_name(&self.split).ok_or_else(|| DataError::UnknownSplit {
            path: path.to_path_buf(),
            value: self.split.clone(),
        })?;
        if self.id.is_empty() {
            return Err(field(path, "id", "empty"));
        }
        if self.poses.is_empty() {
            return Err(DataError::EmptyTrajectory {
                path: path.to_path_buf(),
                field: "poses".into(),
            });
        }
        for (i, p) in self.poses.iter().enumerate() {
            for (k, v) in p.position.iter().enumerate() {
                if !v.is_finite() {
                    return Err(field(
                        path,
                        format!("poses[{i}].position[{k}]"),
                        format!("not finite ({v})"),
                    ));
                }
            }
            if !p.yaw_rad.is_finite() {
                return Err(field(
                    path,
                    format!("poses[{i}].yaw_rad"),
                    format!("not finite ({})", p.yaw_rad),
                ));
            }
        }
        for (k, v) in self.target.position.iter().enumerate() {
            if !v.is_finite() {
                return Err(field(
                    path,
                    format!("target.position[{k}]"),
                    format!("not finite ({v})"),
                ));
            }
        }
        let max = MAX_IMAGE_SIDE;
        if self.width == 0 || self.height == 0 || self.width > max || self.height > max {
            return Err(field(
                path,
                "width/height",
                format!("{}x{} is not in 1..={max}", self.width, self.height),
            ));
        }
        Ok(split)
    }
}

/// Reads a JSON file (a regular file of at most
/// [`forefly_metrics::MAX_JSON_BYTES`], no repeated keys), mapping parse
/// errors to [`DataError::Json`].
pub(crate) fn read_json(path: &Path) -> Result<Value> {
    let text = forefly_metrics::read_regular_text(path).map_err(io(path))?;
    forefly_metrics::parse_json_strict(&text).map_err(|e| DataError::Json {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

/// Writes an episode into `dir` (created): `episode.json` and
/// `frames.safetensors`; each written to a temporary file, then renamed.
pub fn write_episode(dir: &Path, episode: &EpisodeData) -> Result<()> {
    let meta_path = dir.join("episode.json");
    episode.meta.validate(&meta_path)?;
    episode
        .frames
        .check(&dir.join("frames.safetensors"), &episode.meta)?;
    std::fs::create_dir_all(dir).map_err(create(dir))?;
    let text = serde_json::to_string_pretty(&episode.meta).map_err(|e| DataError::Json {
        path: meta_path.clone(),
        message: e.to_string(),
    })?;
    write_atomic(&meta_path, text.as_bytes())?;
    let bytes = episode
        .frames
        .to_safetensors(&dir.join("frames.safetensors"))?;
    write_atomic(&dir.join("frames.safetensors"), &bytes)
}

/// Reads and validates an episode folder.
pub fn read_episode(dir: &Path) -> Result<EpisodeData> {
    let meta_path = dir.join("episode.json");
    let value = read_json(&meta_path)?;
    let meta: EpisodeMeta = serde_json::from_value(value.clone()).map_err(|e| {
        diagnose(&meta_path, &value).unwrap_or(DataError::Json {
            path: meta_path.clone(),
            message: e.to_string(),
        })
    })?;
    meta.validate(&meta_path)?;
    let frames_path = dir.join("frames.safetensors");
    let bytes = forefly_metrics::read_regular_binary(&frames_path).map_err(io(&frames_path))?;
    let frames = Frames::from_safetensors(&frames_path, &bytes)?;
    frames.check(&frames_path, &meta)?;
    Ok(EpisodeData { meta, frames })
}

/// Names the first malformed coordinate of `poses` or `target` when serde's
/// message would not (it reports a line and column, not a field path).
fn diagnose(path: &Path, v: &Value) -> Option<DataError> {
    let check = |name: String, x: &Value, n: usize| -> Option<DataError> {
        let Some(arr) = x.as_array() else {
            return Some(field(
                path,
                name,
                format!("expected a list of {n} numbers, got {x}"),
            ));
        };
        if arr.len() != n {
            return Some(field(
                path,
                name,
                format!("expected {n} numbers, got {}", arr.len()),
            ));
        }
        arr.iter()
            .enumerate()
            .find(|(_, c)| !c.is_number())
            .map(|(k, c)| {
                field(
                    path,
                    format!("{name}[{k}]"),
                    format!("expected a finite number, got {c}"),
                )
            })
    };
    if let Some(poses) = v.get("poses").and_then(Value::as_array) {
        for (i, p) in poses.iter().enumerate() {
            if let Some(e) = check(
                format!("poses[{i}].position"),
                p.get("position").unwrap_or(&Value::Null),
                3,
            ) {
                return Some(e);
            }
            if !p.get("yaw_rad").is_some_and(Value::is_number) {
                return Some(field(
                    path,
                    format!("poses[{i}].yaw_rad"),
                    "expected a finite number",
                ));
            }
        }
    }
    let target = v
        .get("target")
        .and_then(|t| t.get("position"))
        .unwrap_or(&Value::Null);
    check("target.position".into(), target, 3)
}

fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    forefly_metrics::write_atomic(path, bytes).map_err(io(path))
}

/// `manifest.json` of a dataset folder: the episode ids, in order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// `"forefly-dataset/1"`.
    pub format: String,
    /// Episode folder names under `episodes/`.
    pub episodes: Vec<String>,
}

/// The format tag of `manifest.json`.
pub const DATASET_FORMAT: &str = "forefly-dataset/1";

/// Writes `manifest.json` for the given episode ids.
pub fn write_manifest(dir: &Path, ids: &[String]) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(create(dir))?;
    let m = Manifest {
        format: DATASET_FORMAT.into(),
        episodes: ids.to_vec(),
    };
    let path = dir.join("manifest.json");
    let text = serde_json::to_string_pretty(&m).map_err(|e| DataError::Json {
        path: path.clone(),
        message: e.to_string(),
    })?;
    write_atomic(&path, text.as_bytes())
}

/// Reads a dataset folder's manifest; episode folders are `dir/episodes/<id>`.
pub fn read_manifest(dir: &Path) -> Result<Manifest> {
    let path = dir.join("manifest.json");
    let m: Manifest = serde_json::from_value(read_json(&path)?).map_err(|e| DataError::Json {
        path: path.clone(),
        message: e.to_string(),
    })?;
    if m.format != DATASET_FORMAT {
        return Err(field(
            &path,
            "format",
            format!("expected {DATASET_FORMAT:?}, got {:?}", m.format),
        ));
    }
    for (i, id) in m.episodes.iter().enumerate() {
        if id.is_empty() || id.contains(['/', '\\']) || id == "." || id == ".." {
            return Err(field(
                &path,
                format!("episodes[{i}]"),
                format!("{id:?} is not a folder name"),
            ));
        }
    }
    Ok(m)
}

/// Reads every episode of a dataset folder, in manifest order.
pub fn read_dataset(dir: &Path) -> Result<Vec<EpisodeData>> {
    read_manifest(dir)?
        .episodes
        .iter()
        .map(|id| {
            let folder = dir.join("episodes").join(id);
            let ep = read_episode(&folder)?;
            if ep.meta.id != *id {
                return Err(field(
                    &folder.join("episode.json"),
                    "id",
                    format!(
                        "{:?}, but the manifest names this folder {id:?}",
                        ep.meta.id
                    ),
                ));
            }
            Ok(ep)
        })
        .collect()
}
impl Frames {
    /// Checks the sizes against each other and against the metadata.
    pub fn check(&self, path: &Path, meta: &EpisodeMeta) -> Result<()> {
        let bad = |tensor: &str, reason: String| DataError::Tensor {
            path: path.to_path_buf(),
            tensor: tensor.into(),
            reason,
        };
        if self.steps != meta.poses.len() {
            return Err(bad(
                "rgb",
                format!(
                    "{} steps, but episode.json has {} poses",
                    self.steps,
                    meta.poses.len()
                ),
            ));
        }
        if (self.width, self.height) != (meta.width, meta.height) {
            return Err(bad(
                "rgb",
                format!(
                    "images are {}x{}, episode.json says {}x{}",
                    self.width, self.height, meta.width, meta.height
                ),
            ));
        }
        let pixels = self.steps * VIEWS.len() * self.height * self.width;
        if self.rgb.len() != 3 * pixels {
            return Err(bad(
                "rgb",
                format!(
                    "{} bytes for shape {:?}",
                    self.rgb.len(),
                    self.shape(Some(3))
                ),
            ));
        }
        for (name, t) in [("depth", &self.depth), ("semantic", &self.semantic)] {
            if let Some(t) = t
                && t.len() != pixels
            {
                return Err(bad(
                    name,
                    format!("{} bytes for shape {:?}", t.len(), self.shape(None)),
                ));
            }
        }
        Ok(())
    }
}
