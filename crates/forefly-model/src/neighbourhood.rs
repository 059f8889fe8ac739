//! The pixel detector's inputs ([`crate::PixelDetector::neighbourhoods`])
//! gathered in host memory on a CPU backend: one pass writes every pixel's
//! row in its final place. As tensor ops the same inputs take a narrow and a
//! reshape (a copy) per neighbourhood sample, a concatenation of the 50 and
//! a transpose, each a pass over `[B, N, H * W]`: in a closed-loop
//! evaluation those copies were about a third of the detector's time.
//! The values are bit for bit the tensor ops' (the same `f32` operations in
//! the same order; a test compares them), and the input is data (views),
//! never a parameter, so no gradient is lost.

use burn::tensor::{Device, Tensor, TensorData};
use rayon::prelude::*;

/// How the rows are laid out (the detector's settings).
#[derive(Debug, Clone)]
pub(crate) struct Layout<'a> {
    /// Neighbourhood radius `r`, pixels.
    pub(crate) radius: usize,
    /// Dilations, each at least 1.
    pub(crate) dilations: &'a [usize],
    /// Metres per unit of the depth channel.
    pub(crate) depth_range_m: f32,
    /// Relative depths are clipped to this many metres and divided by half
    /// of it.
    pub(crate) relative_m: f32,
    /// Each pixel's `(u, v)`, when they enter.
    pub(crate) places: Option<Vec<[f64; 2]>>,
}

/// The rows of [`crate::PixelDetector::neighbourhoods`] for `values` (the
/// images, `[B, C, H, W]` row-major, with the cosines already applied to
/// the depth channel) and `means` (`[B, C]`, the view's channel means).
///
/// # Shapes
/// - values: `[B, C, H, W]`; means: `[B, C]` -> `[B, H * W, N]`
pub(crate) fn rows(
    values: &[f32],
    means: &[f32],
    [b, c, h, w]: [usize; 4],
    layout: &Layout<'_>,
    device: &Device,
) -> Tensor<3> {
    let r = layout.radius;
    let side = 2 * r + 1;
    let pad = r * layout.dilations.iter().copied().max().unwrap_or(1);
    // Each view zero-padded by `pad` and its channels interleaved, so a
    // sample's channels are one contiguous run and every sample is a fixed
    // step from the pixel: no bounds to check per value.
    let (ph, pw) = (h + 2 * pad, w + 2 * pad);
    let plane = h * w;
    let mut padded = vec![0.0f32; b * ph * pw * c];
    for (bi, view) in padded.chunks_exact_mut(ph * pw * c).enumerate() {
        let image = &values[bi * c * plane..(bi + 1) * c * plane];
        for y in 0..h {
            for x in 0..w {
                let at = ((y + pad) * pw + x + pad) * c;
                for ch in 0..c {
                    view[at + ch] = image[ch * plane + y * w + x];
                }
            }
        }
    }
    // Each sample's step from the pixel, in padded pixels (always >= 0
    // from the pixel's window corner).
    let steps: Vec<usize> = layout
        .dilations
        .iter()
        .flat_map(|&d| {
            (0..side).flat_map(move |dy| {
                (0..side).map(move |dx| (pad + d * dy - d * r) * pw + pad + d * dx - d * r)
            })
        })
        .collect();
    let samples = steps.len();
    let relative = if c >= 4 { samples } else { 0 };
    let places = if layout.places.is_some() { 2 } else { 0 };
    let n = c * samples + c + relative + places;
    let mut out = vec![0.0f32; b * plane * n];
    // One image row of one view per task, across rayon's current pool.
    out.par_chunks_exact_mut(w * n)
        .enumerate()
        .for_each(|(task, line)| {
            let (bi, i) = (task / h, task % h);
            let view = &padded[bi * ph * pw * c..(bi + 1) * ph * pw * c];
            let mean = &means[bi * c..(bi + 1) * c];
            for (j, row) in line.chunks_exact_mut(n).enumerate() {
                // The padded pixel at the window's top-left corner.
                let corner = i * pw + j;
                let (near, rest) = row.split_at_mut(c * samples);
                match c {
                    3 => gather::<3>(near, view, corner, &steps),
                    4 => gather::<4>(near, view, corner, &steps),
                    _ => {
                        for (dst, &step) in near.chunks_exact_mut(c).zip(&steps) {
                            let at = (corner + step) * c;
                            dst.copy_from_slice(&view[at..at + c]);
                        }
                    }
                }
                let (m, rest) = rest.split_at_mut(c);
                m.copy_from_slice(mean);
                let (rel, uv) = rest.split_at_mut(relative);
                if c >= 4 {
                    let centre = view[((i + pad) * pw + j + pad) * c + 3];
                    for (v, &step) in rel.iter_mut().zip(&steps) {
                        let d = view[(corner + step) * c + 3];
                        *v = ((d - centre) * layout.depth_range_m)
                            .clamp(-layout.relative_m, layout.relative_m)
                            / (layout.relative_m / 2.0);
                    }
                }
                if let Some(p) = &layout.places {
                    let k = i * w + j;
                    uv[0] = p[k][0] as f32;
                    uv[1] = p[k][1] as f32;
                }
            }
        });
    Tensor::from_data(TensorData::new(out, [b, plane, n]), device)
}

/// Copies each sample's `C` interleaved channels (`C` known at compile
/// time, so each is a fixed-size move, not a call to `memcpy`).
#[inline(always)]
fn gather<const C: usize>(near: &mut [f32], view: &[f32], corner: usize, steps: &[usize]) {
    for (dst, &step) in near.chunks_exact_mut(C).zip(steps) {
        let at = (corner + step) * C;
        let src: &[f32; C] = view[at..at + C].try_into().expect("C values");
        let dst: &mut [f32; C] = dst.try_into().expect("C values");
        *dst = *src;
    }
}
