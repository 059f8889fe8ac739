//! What the network's frozen encoder makes of observations: the pixels it
//! reads, and `ψ` of five views with the down view's pixel-detector pair
//! scores beside it.

use burn::tensor::{Device, Tensor, TensorData};
use forefly_data::VIEWS;
use forefly_model::{DOWN_VIEW, VisualEncoder};

use crate::error::{AgentError, Result};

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
/// bytes, `depth` `[n, 5, H, W]` bytes where the encoder reads depth), and
/// the down views' pixel-detector pair scores `[n, 17, P]` (empty without
/// a detector).
pub(crate) fn encode_views(
    encoder: &VisualEncoder,
    rgb: &[u8],
    depth: Option<&[u8]>,
    [n, h, w]: [usize; 3],
    device: &Device,
) -> Result<(Vec<f32>, Vec<f32>)> {
    let c = encoder.channels();
    let pixels = image_pixels(c, rgb, depth, n * VIEWS.len(), h * w)?;
    let images = Tensor::<5>::from_data(TensorData::new(pixels, [n, VIEWS.len(), c, h, w]), device);
    let pairs =
        encoder.detector_pairs(images.clone().narrow(1, DOWN_VIEW, 1).reshape([n, c, h, w]));
    Ok((
        crate::error::host(encoder.forward(images), "ψ features")?,
        match pairs {
            Some(p) => crate::error::host(p, "pixel-detector pair scores")?,
            None => Vec::new(),
        },
    ))
}
