//! `ψ(o_t)` of every frame of an episode, computed once: the visual encoder
//! is frozen during ForeFly training (Sec. 3.4), so its features, the model's
//! view tokens, its memories (appendix A.2: front-view tokens only) and the
//! latent targets of eq. `supp_dual_targets`, never change between epochs.

use std::collections::HashMap;
use std::path::Path;

use burn::tensor::{Device, Tensor, TensorData};
use forefly_data::{Frames, VIEWS};
use forefly_model::{TOKENS_PER_VIEW, VisualEncoder};
use safetensors::{Dtype, SafeTensors};

use crate::error::{AgentError, Result};

/// The tensor name inside a feature file.
pub const FEATURES_KEY: &str = "features";
/// Metadata key naming the encoder the features came from.
const ENCODER_KEY: &str = "encoder";
/// The metadata key of the values' CRC-32 (hex).
const CRC_KEY: &str = "crc32";

/// Features `[T, 5, 17, d]` (row-major f32) of one episode's frames.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeFeatures {
    steps: usize,
    d: usize,
    values: Vec<f32>,
}

impl EpisodeFeatures {
    /// Encodes every frame of `frames` with `encoder`, `chunk` frames per
    /// forward pass.
    ///
    /// # Shapes
    /// RGB `[T, 5, H, W, 3]` bytes -> `[T, 5, 17, d]`.
    pub fn encode(
        encoder: &VisualEncoder,
        frames: &Frames,
        device: &Device,
        chunk: usize,
    ) -> Result<Self> {
        let size = encoder.image_size();
        if frames.height != size || frames.width != size {
            return Err(AgentError::FrameSize {
                width: frames.width,
                height: frames.height,
                expected: size,
            });
        }
        let (h, w) = (frames.height, frames.width);
        let per_frame = VIEWS.len() * h * w;
        let mut values = Vec::new();
        for start in (0..frames.steps).step_by(chunk.max(1)) {
            let n = chunk.max(1).min(frames.steps - start);
            let rgb = &frames.rgb[3 * start * per_frame..3 * (start + n) * per_frame];
            let depth = frames
                .depth
                .as_deref()
                .map(|d| &d[start * per_frame..(start + n) * per_frame]);
            values.extend(encode_views(encoder, rgb, depth, [n, h, w], device)?);
        }
        let d = values.len() / (frames.steps.max(1) * VIEWS.len() * TOKENS_PER_VIEW);
        Ok(Self {
            steps: frames.steps,
            d,
            values,
        })
    }

    /// Features from values computed elsewhere (another encoder), laid out
    /// `[T, 5, 17, d]` row-major; the length must match.
    pub fn from_values(steps: usize, d: usize, values: Vec<f32>) -> Result<Self> {
        let want = steps * VIEWS.len() * TOKENS_PER_VIEW * d;
        if steps == 0 || d == 0 || values.len() != want {
            return Err(AgentError::FeatureShape {
                values: values.len(),
                steps,
                d,
                expected: want,
            });
        }
        Ok(Self { steps, d, values })
    }

    /// Appends frame `T` (`5 * 17 * d` values, as [`frame`](Self::frame)).
    pub(crate) fn push(&mut self, frame: &[f32]) {
        debug_assert_eq!(frame.len(), VIEWS.len() * TOKENS_PER_VIEW * self.d);
        self.values.extend_from_slice(frame);
        self.steps += 1;
    }

    /// The first `steps` frames (all of them when `steps >= T`).
    pub fn truncated(&self, steps: usize) -> Self {
        let steps = steps.min(self.steps);
        let n = VIEWS.len() * TOKENS_PER_VIEW * self.d;
        Self {
            steps,
            d: self.d,
            values: self.values[..steps * n].to_vec(),
        }
    }

    /// Frames `T`.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// Token width `d`.
    pub fn d(&self) -> usize {
        self.d
    }

    /// The 17 tokens of view `v` (0 = front) of frame `t`, `17 * d` values.
    pub fn view(&self, t: usize, v: usize) -> &[f32] {
        let n = TOKENS_PER_VIEW * self.d;
        let k = (t * VIEWS.len() + v) * n;
        &self.values[k..k + n]
    }

    /// All five views of frame `t`, `5 * 17 * d` values.
    pub fn frame(&self, t: usize) -> &[f32] {
        let n = VIEWS.len() * TOKENS_PER_VIEW * self.d;
        &self.values[t * n..(t + 1) * n]
    }

    /// The front view's global token `g_t`, `d` values (the route memory's
    /// entry, appendix A.2).
    pub fn global(&self, t: usize) -> &[f32] {
        &self.view(t, 0)[..self.d]
    }

    /// Writes the features as safetensors, recording `encoder` (any string
    /// that identifies the encoder's weights) so a stale cache is refused.
    pub fn save(&self, path: &Path, encoder: &str) -> Result<()> {
        let bytes: Vec<u8> = self.values.iter().flat_map(|v| v.to_le_bytes()).collect();
        let shape = vec![self.steps, VIEWS.len(), TOKENS_PER_VIEW, self.d];
        let bad = |reason: String| AgentError::Cache {
            path: path.to_path_buf(),
            reason,
        };
        let view = safetensors::tensor::TensorView::new(Dtype::F32, shape, &bytes)
            .map_err(|e| bad(e.to_string()))?;
        let meta = HashMap::from([
            (ENCODER_KEY.to_string(), encoder.to_string()),
            (
                CRC_KEY.to_string(),
                format!("{:08x}", crc32fast::hash(&bytes)),
            ),
        ]);
        let data = safetensors::serialize([(FEATURES_KEY, view)], Some(meta))
            .map_err(|e| bad(e.to_string()))?;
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
        let found = meta
            .metadata()
            .as_ref()
            .and_then(|m| m.get(ENCODER_KEY))
            .cloned()
            .unwrap_or_default();
        if found != encoder {
            return Err(bad(format!(
                "made by encoder `{found}`, expected `{encoder}` (stale cache)"
            )));
        }
        let st = SafeTensors::deserialize(&bytes).map_err(|e| bad(e.to_string()))?;
        let t = st
            .tensor(FEATURES_KEY)
            .map_err(|e| bad(format!("`{FEATURES_KEY}`: {e}")))?;
        if t.dtype() != Dtype::F32 {
            return Err(bad(format!("dtype {:?}, expected F32", t.dtype())));
        }
        let shape = t.shape();
        if shape.len() != 4
            || shape[0] == 0
            || shape[1] != VIEWS.len()
            || shape[2] != TOKENS_PER_VIEW
            || shape[3] != d
        {
            return Err(bad(format!(
                "shape {shape:?}, expected [T >= 1, {}, {TOKENS_PER_VIEW}, {d}]",
                VIEWS.len()
            )));
        }
        // The format has no checksum of its own: a flipped bit in the values
        // would read back as a valid feature.
        let want = meta.metadata().as_ref().and_then(|m| m.get(CRC_KEY));
        let got = format!("{:08x}", crc32fast::hash(t.data()));
        if want != Some(&got) {
            return Err(bad(format!(
                "checksum {got} of the values, recorded {} (a damaged file)",
                want.map_or("none", String::as_str)
            )));
        }
        let values = t
            .data()
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        Ok(Self {
            steps: shape[0],
            d,
            values,
        })
    }
}

/// The encoder's input of `count` images: RGB (`[count, H, W, 3]` bytes)
/// and, for an encoder of 4 channels, depth (`[count, H, W]` bytes,
/// [`forefly_data::depth_byte`]) as the fourth; values in `[0, 1]`, laid
/// out `[count, C, H, W]`.
pub fn image_pixels(
    channels: usize,
    rgb: &[u8],
    depth: Option<&[u8]>,
    count: usize,
    hw: usize,
) -> Result<Vec<f32>> {
    let depth = match (channels, depth) {
        (3, _) => None,
        (_, Some(d)) => Some(d),
        (_, None) => return Err(AgentError::MissingDepth { channels }),
    };
    let mut out = Vec::with_capacity(count * channels * hw);
    for k in 0..count {
        let img = &rgb[3 * k * hw..3 * (k + 1) * hw];
        for c in 0..3 {
            out.extend((0..hw).map(|p| f32::from(img[3 * p + c]) / 255.0));
        }
        if let Some(d) = depth {
            out.extend(
                d[k * hw..(k + 1) * hw]
                    .iter()
                    .map(|&b| f32::from(b) / 255.0),
            );
        }
    }
    Ok(out)
}

/// `ψ` of `n` observations of five views each (`rgb` `[n, 5, H, W, 3]`
/// bytes, `depth` `[n, 5, H, W]` bytes where the encoder reads depth).
pub(crate) fn encode_views(
    encoder: &VisualEncoder,
    rgb: &[u8],
    depth: Option<&[u8]>,
    [n, h, w]: [usize; 3],
    device: &Device,
) -> Result<Vec<f32>> {
    let c = encoder.channels();
    let pixels = image_pixels(c, rgb, depth, n * VIEWS.len(), h * w)?;
    let images = Tensor::<5>::from_data(TensorData::new(pixels, [n, VIEWS.len(), c, h, w]), device);
    encoder
        .forward(images)
        .into_data()
        .convert::<f32>()
        .try_to_vec()
        .map_err(|e| AgentError::Readback {
            what: "ψ features",
            reason: format!("{e:?}"),
        })
}

#[cfg(test)]
mod tests {
    use super::*;
    use forefly_model::{DeviceChoice, VisualEncoderConfig};

    fn frames(steps: usize, size: usize) -> Frames {
        let n = steps * VIEWS.len() * size * size * 3;
        Frames {
            steps,
            height: size,
            width: size,
            rgb: (0..n).map(|i| (i * 31 % 251) as u8).collect(),
            depth: None,
            semantic: None,
        }
    }

    fn temp(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("forefly-feat-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).expect("temp");
        d
    }

    #[test]
    fn cached_features_equal_a_direct_forward_and_survive_a_round_trip() {
        let device = DeviceChoice::Flex.device().expect("flex");
        device.seed(1);
        let enc = VisualEncoderConfig::new(48, 12, 16, 1, 2, 16)
            .init(&device)
            .expect("valid");
        let f = frames(5, 48);
        // Chunks of 2 (uneven) give the same numbers as one pass of 5.
        let a = EpisodeFeatures::encode(&enc, &f, &device, 2).expect("encode");
        let b = EpisodeFeatures::encode(&enc, &f, &device, 5).expect("encode");
        assert_eq!((a.steps(), a.d()), (5, 16));
        let diff = a
            .values
            .iter()
            .zip(&b.values)
            .map(|(p, q)| (p - q).abs())
            .fold(0.0f32, f32::max);
        assert!(diff < 1e-5, "{diff}");
        assert_eq!(a.frame(3).len(), 5 * 17 * 16);
        assert_eq!(a.global(3), &a.view(3, 0)[..16]);
        assert_eq!(&a.frame(3)[17 * 16..2 * 17 * 16], a.view(3, 1));

        let dir = temp("roundtrip");
        let path = dir.join("f.safetensors");
        a.save(&path, "enc-v1").expect("save");
        assert_eq!(EpisodeFeatures::load(&path, "enc-v1", 16).expect("load"), a);
        let stale = EpisodeFeatures::load(&path, "enc-v2", 16).expect_err("stale");
        assert!(stale.to_string().contains("stale"), "{stale}");
        assert!(matches!(
            EpisodeFeatures::load(&path, "enc-v1", 32),
            Err(AgentError::Cache { .. })
        ));
        let bytes = std::fs::read(&path).expect("read");
        // One flipped bit in the last value: the length and header still
        // read, the checksum does not.
        let mut flipped = bytes.clone();
        *flipped.last_mut().expect("bytes") ^= 0x01;
        std::fs::write(&path, &flipped).expect("write");
        let err = EpisodeFeatures::load(&path, "enc-v1", 16).expect_err("damaged");
        assert!(err.to_string().contains("checksum"), "{err}");
        std::fs::write(&path, &bytes[..bytes.len() - 7]).expect("write");
        assert!(matches!(
            EpisodeFeatures::load(&path, "enc-v1", 16),
            Err(AgentError::Cache { .. })
        ));
        assert!(matches!(
            EpisodeFeatures::load(&dir.join("none"), "enc-v1", 16),
            Err(AgentError::Io { .. })
        ));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn frames_of_another_size_are_refused() {
        let device = DeviceChoice::Flex.device().expect("flex");
        let enc = VisualEncoderConfig::new(48, 12, 16, 1, 2, 16)
            .init(&device)
            .expect("valid");
        let e = EpisodeFeatures::encode(&enc, &frames(2, 36), &device, 4).expect_err("size");
        assert!(e.to_string().contains("36x36"), "{e}");
    }
}
