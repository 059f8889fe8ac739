//! The images of one episode as `u8` tensors in a safetensors file:
//! `rgb [T, 5, H, W, 3]`, and optionally `depth [T, 5, H, W]`
//! (`255 * min(d, 100 m) / 100 m`, TravelUAV's convention) and
//! `semantic [T, 5, H, W]` (class ids).

use std::collections::HashMap;
use std::path::Path;

use safetensors::tensor::{Dtype, SafeTensors, TensorView};

use crate::error::{DataError, Result};

/// The five views, in the order of the `V` axis of the frame tensors.
pub const VIEWS: [&str; 5] = ["front", "rear", "left", "right", "down"];

/// The widest or tallest image decoded, pixels (as `episode.json`'s
/// `width` and `height`).
pub const MAX_IMAGE_SIDE: usize = 4096;

/// All frames of an episode.
#[derive(Debug, Clone, PartialEq)]
pub struct Frames {
    /// Steps `T`.
    pub steps: usize,
    /// Height, pixels.
    pub height: usize,
    /// Width, pixels.
    pub width: usize,
    /// `T * 5 * H * W * 3` bytes.
    pub rgb: Vec<u8>,
    /// `T * 5 * H * W` bytes, if recorded.
    pub depth: Option<Vec<u8>>,
    /// `T * 5 * H * W` class ids, if recorded.
    pub semantic: Option<Vec<u8>>,
}

/// Range of the depth bytes, metres: TravelUAV's depth images store
/// `clip(m, 0, 100) / 100 * 255`.
pub const DEPTH_RANGE_M: f32 = 100.0;

/// A depth in metres as the byte TravelUAV's depth images store
/// ([`DEPTH_RANGE_M`]); a non-finite depth (no hit) reads as the far end.
pub fn depth_byte(metres: f32) -> u8 {
    let m = if metres.is_finite() {
        metres
    } else {
        DEPTH_RANGE_M
    };
    (m.clamp(0.0, DEPTH_RANGE_M) / DEPTH_RANGE_M * 255.0).round() as u8
}

impl Frames {
    /// Bytes of one view image (`H * W * 3`).
    pub fn image_len(&self) -> usize {
        self.height * self.width * 3
    }

    /// The RGB image of step `t`, view `v` (`H * W * 3` bytes).
    pub fn rgb_view(&self, t: usize, v: usize) -> &[u8] {
        let n = self.image_len();
        let k = (t * VIEWS.len() + v) * n;
        &self.rgb[k..k + n]
    }

    pub(crate) fn shape(&self, channels: Option<usize>) -> Vec<usize> {
        let mut s = vec![self.steps, VIEWS.len(), self.height, self.width];
        s.extend(channels);
        s
    }

    /// Serialises to safetensors bytes.
    pub fn to_safetensors(&self, path: &Path) -> Result<Vec<u8>> {
        let err = |e: safetensors::SafeTensorError| DataError::Tensor {
            path: path.to_path_buf(),
            tensor: "*".into(),
            reason: e.to_string(),
        };
        let mut tensors: Vec<(String, TensorView<'_>)> = vec![(
            "rgb".into(),
            TensorView::new(Dtype::U8, self.shape(Some(3)), &self.rgb).map_err(err)?,
        )];
        for (name, t) in [("depth", &self.depth), ("semantic", &self.semantic)] {
            if let Some(t) = t {
                tensors.push((
                    name.into(),
                    TensorView::new(Dtype::U8, self.shape(None), t).map_err(err)?,
                ));
            }
        }
        let info: HashMap<String, String> = HashMap::from([("views".to_owned(), VIEWS.join(","))]);
        safetensors::serialize(tensors, Some(info)).map_err(err)
    }

    /// Parses safetensors bytes (`rgb` required, `depth` and `semantic` optional).
    pub fn from_safetensors(path: &Path, bytes: &[u8]) -> Result<Self> {
        let bad = |tensor: &str, reason: String| DataError::Tensor {
            path: path.to_path_buf(),
            tensor: tensor.into(),
            reason,
        };
        let st = SafeTensors::deserialize(bytes)
            .map_err(|e| bad("*", format!("not a safetensors file: {e}")))?;
        let rgb = st.tensor("rgb").map_err(|_| bad("rgb", "missing".into()))?;
        if rgb.dtype() != Dtype::U8 {
            return Err(bad("rgb", format!("dtype {:?}, expected U8", rgb.dtype())));
        }
        let s = rgb.shape();
        if s.len() != 5 || s[1] != VIEWS.len() || s[4] != 3 {
            return Err(bad("rgb", format!("shape {s:?}, expected [T, 5, H, W, 3]")));
        }
        let (steps, height, width) = (s[0], s[2], s[3]);
        let optional = |name: &str| -> Result<Option<Vec<u8>>> {
            match st.tensor(name) {
                Ok(t) => {
                    if t.dtype() != Dtype::U8 || t.shape() != [steps, VIEWS.len(), height, width] {
                        return Err(bad(
                            name,
                            format!(
                                "{:?} {:?}, expected U8 [{steps}, 5, {height}, {width}]",
                                t.dtype(),
                                t.shape()
                            ),
                        ));
                    }
                    Ok(Some(t.data().to_vec()))
                }
                Err(_) => Ok(None),
            }
        };
        let depth = optional("depth")?;
        let semantic = optional("semantic")?;
        Ok(Self {
            steps,
            height,
            width,
            rgb: rgb.data().to_vec(),
            depth,
            semantic,
        })
    }
}
