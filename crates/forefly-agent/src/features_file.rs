//! An episode's features on disk: one safetensors file, each tensor with
//! its own CRC-32, the encoder that made them named so a stale cache is
//! refused.

use std::collections::HashMap;
use std::path::Path;

use forefly_data::VIEWS;
use forefly_model::TOKENS_PER_VIEW;
use safetensors::tensor::TensorView;
use safetensors::{Dtype, SafeTensors};

use crate::clearance::CLEARANCE_VALUES;
use crate::error::{AgentError, Result};
use crate::features::EpisodeFeatures;

/// The tensor name inside a feature file.
pub const FEATURES_KEY: &str = "features";
/// Metadata key naming the encoder the features came from.
const ENCODER_KEY: &str = "encoder";
/// The metadata key of the values' CRC-32 (hex).
const CRC_KEY: &str = "crc32";
/// The tensor name of the down view's pixel-detector pair scores.
const PAIRS_KEY: &str = "down_pairs";
/// The tensor name of the frames' clearance.
const CLEARANCE_KEY: &str = "clearance";

/// The metadata key of tensor `key`'s CRC-32 (the features' own is
/// [`CRC_KEY`], as files before the others were written).
fn crc_key(key: &str) -> String {
    if key == FEATURES_KEY {
        CRC_KEY.to_string()
    } else {
        format!("{key}_crc32")
    }
}

fn le_bytes(values: &[f32]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

fn floats(b: &[u8]) -> Vec<f32> {
    b.chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect()
}

impl EpisodeFeatures {
    /// Writes the features as safetensors, recording `encoder` (any string
    /// that identifies the encoder's weights) so a stale cache is refused.
    pub fn save(&self, path: &Path, encoder: &str) -> Result<()> {
        let bad = |reason: String| AgentError::Cache {
            path: path.to_path_buf(),
            reason,
        };
        let mut parts: Vec<(&str, Vec<usize>, Vec<u8>)> = vec![(
            FEATURES_KEY,
            vec![self.steps, VIEWS.len(), TOKENS_PER_VIEW, self.d],
            le_bytes(&self.values),
        )];
        if self.pairs > 0 {
            parts.push((
                PAIRS_KEY,
                vec![self.steps, TOKENS_PER_VIEW, self.pairs],
                le_bytes(&self.pair_values),
            ));
        }
        if !self.clearance.is_empty() {
            parts.push((
                CLEARANCE_KEY,
                vec![self.steps, CLEARANCE_VALUES],
                le_bytes(&self.clearance),
            ));
        }
        let mut meta = HashMap::from([(ENCODER_KEY.to_string(), encoder.to_string())]);
        let mut tensors = Vec::with_capacity(parts.len());
        for (key, shape, bytes) in &parts {
            meta.insert(crc_key(key), format!("{:08x}", crc32fast::hash(bytes)));
            let view = TensorView::new(Dtype::F32, shape.clone(), bytes)
                .map_err(|e| bad(e.to_string()))?;
            tensors.push((*key, view));
        }
        let data = safetensors::serialize(tensors, Some(meta)).map_err(|e| bad(e.to_string()))?;
        forefly_metrics::write_atomic(path, &data).map_err(crate::error::io(path))
    }

    /// Reads features written by [`save`](Self::save) for the encoder
    /// `encoder` with width `d`.
    pub fn load(path: &Path, encoder: &str, d: usize) -> Result<Self> {
        let bytes =
            forefly_metrics::read_regular_binary(path).map_err(|source| AgentError::Io {
                path: path.to_path_buf(),
                source,
            })?;
        let bad = |reason: String| AgentError::Cache {
            path: path.to_path_buf(),
            reason,
        };
        let (_, meta) = SafeTensors::read_metadata(&bytes).map_err(|e| bad(e.to_string()))?;
        let meta = meta.metadata().clone().unwrap_or_default();
        let found = meta.get(ENCODER_KEY).cloned().unwrap_or_default();
        if found != encoder {
            return Err(bad(format!(
                "made by encoder `{found}`, expected `{encoder}` (stale cache)"
            )));
        }
        let st = SafeTensors::deserialize(&bytes).map_err(|e| bad(e.to_string()))?;
        // One tensor, checked against the shape `fits` accepts and its
        // checksum (the format has none of its own: a flipped bit would
        // read back as a valid value); `None` where the file has none.
        let read = |key: &str, fits: &dyn Fn(&[usize]) -> bool, want: &str| {
            let Ok(t) = st.tensor(key) else {
                return Ok(None);
            };
            if t.dtype() != Dtype::F32 || !fits(t.shape()) {
                return Err(bad(format!(
                    "`{key}`: {:?} {:?}, expected F32 {want}",
                    t.dtype(),
                    t.shape()
                )));
            }
            let recorded = meta.get(&crc_key(key));
            let got = format!("{:08x}", crc32fast::hash(t.data()));
            if recorded != Some(&got) {
                return Err(bad(format!(
                    "checksum {got} of `{key}`, recorded {} (a damaged file)",
                    recorded.map_or("none", String::as_str)
                )));
            }
            Ok(Some((t.shape().to_vec(), floats(t.data()))))
        };
        let views = VIEWS.len();
        let (shape, values) = read(
            FEATURES_KEY,
            &|s| s.len() == 4 && s[0] > 0 && s[1] == views && s[2] == TOKENS_PER_VIEW && s[3] == d,
            &format!("[T >= 1, {views}, {TOKENS_PER_VIEW}, {d}]"),
        )?
        .ok_or_else(|| bad(format!("no `{FEATURES_KEY}` tensor")))?;
        let steps = shape[0];
        let (pairs, pair_values) = read(
            PAIRS_KEY,
            &|s| s.len() == 3 && s[0] == steps && s[1] == TOKENS_PER_VIEW && s[2] > 0,
            &format!("[{steps}, {TOKENS_PER_VIEW}, P >= 1]"),
        )?
        .map_or((0, Vec::new()), |(s, v)| (s[2], v));
        let clearance = read(
            CLEARANCE_KEY,
            &|s| s == [steps, CLEARANCE_VALUES],
            &format!("[{steps}, {CLEARANCE_VALUES}]"),
        )?
        .map_or(Vec::new(), |(_, v)| v);
        Ok(Self {
            steps,
            d,
            values,
            pairs,
            pair_values,
            clearance,
        })
    }
}
