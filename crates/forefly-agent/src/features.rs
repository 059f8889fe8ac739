//! `ψ(o_t)` of every frame of an episode, computed once: the visual encoder
//! is frozen during ForeFly training (Sec. 3.4), so its features, the model's
//! view tokens, its memories (appendix A.2: front-view tokens only) and the
//! latent targets of eq. `supp_dual_targets`, never change between epochs.

use burn::tensor::Device;
use forefly_data::{Frames, VIEWS};
use forefly_model::{TOKENS_PER_VIEW, VisualEncoder};

use crate::clearance::{CLEARANCE_VALUES, ClearanceSensor};
use crate::encode::encode_views;
use crate::error::{AgentError, Result};

/// Features `[T, 5, 17, d]` (row-major f32) of one episode's frames, and,
/// for an encoder with a pixel detector, the down view's pair scores
/// `[T, 17, P]` ([`VisualEncoder::detector_pairs`]); for frames with depth,
/// the clearance of each `[T, 17]` ([`ClearanceSensor`]).
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeFeatures {
    pub(crate) steps: usize,
    pub(crate) d: usize,
    pub(crate) values: Vec<f32>,
    /// Pairs per token `P` (0: no detector).
    pub(crate) pairs: usize,
    pub(crate) pair_values: Vec<f32>,
    /// `[T, CLEARANCE_VALUES]`, or empty (frames without depth).
    pub(crate) clearance: Vec<f32>,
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
        let (mut values, mut pair_values) = (Vec::new(), Vec::new());
        let sensor = ClearanceSensor::for_frames(w, h);
        let mut clearance = Vec::new();
        if let Some(depth) = frames.depth.as_deref() {
            for frame in depth.chunks_exact(per_frame).take(frames.steps) {
                clearance.extend(sensor.measure(frame)?);
            }
        }
        for start in (0..frames.steps).step_by(chunk.max(1)) {
            let n = chunk.max(1).min(frames.steps - start);
            let rgb = &frames.rgb[3 * start * per_frame..3 * (start + n) * per_frame];
            let depth = frames
                .depth
                .as_deref()
                .map(|d| &d[start * per_frame..(start + n) * per_frame]);
            let (v, p) = encode_views(encoder, rgb, depth, [n, h, w], device)?;
            values.extend(v);
            pair_values.extend(p);
        }
        let d = values.len() / (frames.steps.max(1) * VIEWS.len() * TOKENS_PER_VIEW);
        Ok(Self {
            steps: frames.steps,
            d,
            values,
            pairs: encoder.detector_pair_count(),
            pair_values,
            clearance,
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
        Ok(Self {
            steps,
            d,
            values,
            pairs: 0,
            pair_values: Vec::new(),
            clearance: Vec::new(),
        })
    }

    /// The same features with the down view's pair scores `[T, 17, P]`
    /// (row-major); the length must match.
    pub fn with_pairs(mut self, pairs: usize, values: Vec<f32>) -> Result<Self> {
        let want = self.steps * TOKENS_PER_VIEW * pairs;
        if pairs == 0 || values.len() != want {
            return Err(AgentError::FeatureShape {
                values: values.len(),
                steps: self.steps,
                d: pairs,
                expected: want,
            });
        }
        self.pairs = pairs;
        self.pair_values = values;
        Ok(self)
    }

    /// The same features with the clearance of every frame `[T, 17]`
    /// ([`ClearanceSensor::measure`], row-major); the length must match.
    pub fn with_clearance(mut self, values: Vec<f32>) -> Result<Self> {
        let want = self.steps * CLEARANCE_VALUES;
        if values.len() != want {
            return Err(AgentError::FeatureShape {
                values: values.len(),
                steps: self.steps,
                d: CLEARANCE_VALUES,
                expected: want,
            });
        }
        self.clearance = values;
        Ok(self)
    }

    /// Features of one frame (`5 * 17 * d` values, as [`frame`](Self::frame))
    /// and its pair scores (`17 * P`, empty without a detector).
    pub(crate) fn first(frame: &[f32], pairs: &[f32], clearance: &[f32]) -> Result<Self> {
        let d = frame.len() / (VIEWS.len() * TOKENS_PER_VIEW);
        let mut f = Self::from_values(1, d, frame.to_vec())?;
        if !pairs.is_empty() {
            f = f.with_pairs(pairs.len() / TOKENS_PER_VIEW, pairs.to_vec())?;
        }
        if clearance.is_empty() {
            Ok(f)
        } else {
            f.with_clearance(clearance.to_vec())
        }
    }

    /// Appends frame `T` (`5 * 17 * d` values, as [`frame`](Self::frame)),
    /// its pair scores (`17 * P`, empty without a detector) and its
    /// clearance (17 values, empty without depth, as the first frame's).
    pub(crate) fn push(&mut self, frame: &[f32], pairs: &[f32], clearance: &[f32]) {
        debug_assert_eq!(frame.len(), VIEWS.len() * TOKENS_PER_VIEW * self.d);
        debug_assert_eq!(pairs.len(), TOKENS_PER_VIEW * self.pairs);
        debug_assert_eq!(
            clearance.len(),
            if self.clearance.is_empty() {
                0
            } else {
                CLEARANCE_VALUES
            }
        );
        self.values.extend_from_slice(frame);
        self.pair_values.extend_from_slice(pairs);
        self.clearance.extend_from_slice(clearance);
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
            pairs: self.pairs,
            pair_values: self.pair_values[..steps * TOKENS_PER_VIEW * self.pairs].to_vec(),
            clearance: self.clearance[..(steps * CLEARANCE_VALUES).min(self.clearance.len())]
                .to_vec(),
        }
    }

    /// Pairs per token of the pair scores (0: none).
    pub fn pairs(&self) -> usize {
        self.pairs
    }

    /// The down view's pair scores of frame `t`, `17 * P` values (`None`
    /// without a detector).
    pub fn down_pairs(&self, t: usize) -> Option<&[f32]> {
        let n = TOKENS_PER_VIEW * self.pairs;
        (self.pairs > 0).then(|| &self.pair_values[t * n..(t + 1) * n])
    }

    /// The clearance of frame `t`, 17 values (`None` for frames without
    /// depth).
    pub fn clearance(&self, t: usize) -> Option<&[f32]> {
        self.clearance
            .get(t * CLEARANCE_VALUES..(t + 1) * CLEARANCE_VALUES)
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
    fn pair_scores_travel_with_the_features_and_carry_their_own_checksum() {
        let a = EpisodeFeatures::from_values(2, 3, vec![0.25; 2 * 5 * 17 * 3]).expect("valid");
        assert!(a.down_pairs(0).is_none());
        let pairs: Vec<f32> = (0..2 * 17 * 4).map(|i| -(i as f32) / 10.0).collect();
        assert!(a.clone().with_pairs(4, pairs[1..].to_vec()).is_err());
        let b = a.with_pairs(4, pairs.clone()).expect("pairs");
        assert_eq!(b.pairs(), 4);
        assert_eq!(b.down_pairs(1), Some(&pairs[68..136]));
        assert_eq!(b.truncated(1).down_pairs(0), Some(&pairs[..68]));
        let dir = temp("pairs");
        let path = dir.join("f.safetensors");
        b.save(&path, "enc").expect("save");
        assert_eq!(EpisodeFeatures::load(&path, "enc", 3).expect("load"), b);
        // Each tensor has its checksum: a flipped bit in the file's last
        // value (of whichever tensor the format wrote last) is refused.
        let mut bytes = std::fs::read(&path).expect("read");
        *bytes.last_mut().expect("bytes") ^= 0x01;
        std::fs::write(&path, &bytes).expect("write");
        let err = EpisodeFeatures::load(&path, "enc", 3).expect_err("damaged");
        assert!(err.to_string().contains("checksum"), "{err}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn clearance_travels_with_the_features_and_is_measured_from_depth() {
        let a = EpisodeFeatures::from_values(2, 3, vec![0.5; 2 * 5 * 17 * 3]).expect("valid");
        assert!(a.clearance(0).is_none());
        let c: Vec<f32> = (0..2 * 17).map(|i| i as f32 / 34.0).collect();
        assert!(a.clone().with_clearance(c[1..].to_vec()).is_err());
        let b = a.with_clearance(c.clone()).expect("clearance");
        assert_eq!(b.clearance(1), Some(&c[17..]));
        assert_eq!(b.truncated(1).clearance(0), Some(&c[..17]));
        assert!(b.truncated(1).clearance(1).is_none());
        let dir = temp("clearance");
        let path = dir.join("f.safetensors");
        b.save(&path, "enc").expect("save");
        assert_eq!(EpisodeFeatures::load(&path, "enc", 3).expect("load"), b);
        let _ = std::fs::remove_dir_all(&dir);
        // Encoded frames with depth measure each frame: open sky, all free.
        let device = DeviceChoice::Flex.device().expect("flex");
        let enc = VisualEncoderConfig::new(48, 12, 16, 1, 2, 16)
            .with_channels(4)
            .init(&device)
            .expect("valid");
        let mut f = frames(2, 48);
        f.depth = Some(vec![255; 2 * 5 * 48 * 48]);
        let e = EpisodeFeatures::encode(&enc, &f, &device, 2).expect("encode");
        assert_eq!(e.clearance(1), Some(&[1.0f32; 17][..]));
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
