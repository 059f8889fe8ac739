//! A per-pixel landmark detector for the down view (issue 17, fourth pass):
//! every pixel's class (a landmark class or "none") and palette colour,
//! read from its 5x5 neighbourhood of RGB and depth by a small MLP, then
//! pooled per cell of the 4x4 grid into (class, colour) pair scores that the
//! target grounding head ([`crate::TargetGrounding`]) reads.
//!
//! ```text
//! x_p      = [N_r(p) of every channel; the view's channel means]   (C (2r+1)² + C)
//! h_p      = relu(W_2 relu(W_1 x_p))
//! ℓ^cls_p  = log_softmax(W_c h_p)     (none, then the L landmark classes)
//! ℓ^col_p  = log_softmax(W_k h_p)     (the K named colours)
//! z_{j,(c,k)} = max_{p ∈ cell j} ℓ^cls_{p,1+c} + ℓ^col_{p,k}      j = global, 16 cells
//! ```
//!
//! Why not the ViT's tokens: a car is about 4 x 2 pixels of the 48-pixel
//! down view at the 30 m cruise, and a 12-pixel patch embedded into a
//! 32-wide token does not keep its class and colour apart from the cell's
//! other contents (docs/history/28, 29). The neighbourhood gives each pixel
//! the ground around it, so the object's height above its surroundings
//! (depth) and its extent tell a car from a bus, a tent or a kiosk. The MLP
//! is one matrix product per layer over all pixels (no convolution), so it
//! costs about 0.4 MFLOP per pixel-batch row and trains in seconds on a CPU.

use burn::config::Config;
use burn::module::Module;
use burn::nn::{Linear, LinearConfig};
use burn::tensor::activation::{log_softmax, relu};
use burn::tensor::{Device, Tensor};

/// Relative depths are clipped to this many metres (a landmark stands at
/// most a few metres above its ground; a building's 100 m would swamp the
/// rest) and scaled to `[-2, 2]`.
const RELATIVE_DEPTH_M: f64 = 8.0;

/// Cells per side of the grid the pair scores are pooled over (the
/// encoder's 4x4 local tokens).
const GRID: usize = 4;

/// Configuration of [`PixelDetector`].
#[derive(Config, Debug)]
pub struct PixelDetectorConfig {
    /// Input channels (4: RGB and depth).
    pub channels: usize,
    /// Landmark classes `L` (output 0 is "no landmark").
    pub classes: usize,
    /// Named colours `K`.
    pub colours: usize,
    /// Neighbourhood radius `r`, pixels.
    #[config(default = 2)]
    pub radius: usize,
    /// Dilations of the neighbourhoods, each at least 1 (`[1, 3]`: the
    /// 5x5 pixels around and a 5x5 sample of the 13x13 around, 16 m at the
    /// 30 m cruise: a bus's length and the ground beside a tent).
    #[config(default = "vec![1, 3]")]
    pub dilations: Vec<usize>,
    /// Width of both hidden layers.
    #[config(default = 48)]
    pub hidden: usize,
    /// Metres per unit of the depth channel (the fourth, when there are
    /// four: TravelUAV's 100 m range). Its neighbourhood also enters
    /// relative to the pixel's own depth, in metres clipped to ±8 and
    /// divided by 4, so a car's 2 m above the street is an input of 0.5,
    /// not of 0.02.
    #[config(default = 100.0)]
    pub depth_range_m: f64,
}

impl PixelDetectorConfig {
    /// Builds the detector on `device`.
    pub fn init(&self, device: &Device) -> PixelDetector {
        let side = 2 * self.radius + 1;
        let dilations: Vec<usize> = self.dilations.iter().map(|&d| d.max(1)).collect();
        let samples = side * side * dilations.len().max(1);
        let relative = if self.channels >= 4 { samples } else { 0 };
        let inputs = self.channels * (samples + 1) + relative;
        PixelDetector {
            first: LinearConfig::new(inputs, self.hidden).init(device),
            second: LinearConfig::new(self.hidden, self.hidden).init(device),
            class: LinearConfig::new(self.hidden, 1 + self.classes).init(device),
            colour: LinearConfig::new(self.hidden, self.colours).init(device),
            radius: self.radius,
            dilations: if dilations.is_empty() {
                vec![1]
            } else {
                dilations
            },
            channels: self.channels,
            depth_range_m: self.depth_range_m,
        }
    }
}

/// The detector (see the module documentation).
#[derive(Module, Debug)]
pub struct PixelDetector {
    first: Linear,
    second: Linear,
    class: Linear,
    colour: Linear,
    radius: usize,
    dilations: Vec<usize>,
    channels: usize,
    depth_range_m: f64,
}

/// Every pixel's log-probabilities.
#[derive(Debug, Clone)]
pub struct PixelLogits {
    /// `[B, H * W, 1 + L]`: no landmark, then the landmark classes.
    pub class: Tensor<3>,
    /// `[B, H * W, K]`.
    pub colour: Tensor<3>,
}

impl PixelDetector {
    /// Input channels it reads.
    pub fn channels(&self) -> usize {
        self.channels
    }

    /// Landmark classes `L`.
    pub fn classes(&self) -> usize {
        self.class.weight.val().dims()[1] - 1
    }

    /// Named colours `K`.
    pub fn colours(&self) -> usize {
        self.colour.weight.val().dims()[1]
    }

    /// Each pixel's neighbourhoods (one per dilation `δ`: the `(2r+1)²`
    /// pixels at offsets `δ (i − r, j − r)`) of every channel and the view's
    /// channel means, zero outside the image; with four channels, then each
    /// depth neighbourhood minus the pixel's depth, in metres.
    ///
    /// # Shapes
    /// - images: `[B, C, H, W]` -> `[B, H * W, N]`, `N = C (2r+1)² D + C`
    ///   (`+ (2r+1)² D` with four channels; `D` dilations)
    pub fn neighbourhoods(&self, images: Tensor<4>) -> Tensor<3> {
        let [b, c, h, w] = images.dims();
        let r = self.radius;
        let side = 2 * r + 1;
        let pad = r * self.dilations.iter().copied().max().unwrap_or(1);
        let device = images.device();
        let means = images
            .clone()
            .reshape([b, c, h * w])
            .mean_dim(2)
            .repeat_dim(2, h * w);
        let rows = Tensor::<4>::zeros([b, c, pad, w], &device);
        let padded = Tensor::cat(vec![rows.clone(), images, rows], 2);
        let cols = Tensor::<4>::zeros([b, c, h + 2 * pad, pad], &device);
        let padded = Tensor::cat(vec![cols.clone(), padded, cols], 3);
        let mut parts = Vec::with_capacity(2 * side * side * self.dilations.len() + 1);
        for &dil in &self.dilations {
            for dy in 0..side {
                for dx in 0..side {
                    parts.push(
                        padded
                            .clone()
                            .narrow(2, pad + dy * dil - r * dil, h)
                            .narrow(3, pad + dx * dil - r * dil, w)
                            .reshape([b, c, h * w]),
                    );
                }
            }
        }
        let samples = parts.len();
        if c >= 4 {
            let centre = parts[r * side + r].clone().narrow(1, 3, 1);
            let relative: Vec<Tensor<3>> = parts[..samples]
                .iter()
                .map(|p| {
                    ((p.clone().narrow(1, 3, 1) - centre.clone()) * self.depth_range_m)
                        .clamp(-RELATIVE_DEPTH_M, RELATIVE_DEPTH_M)
                        / (RELATIVE_DEPTH_M / 2.0)
                })
                .collect();
            parts.push(means);
            parts.extend(relative);
        } else {
            parts.push(means);
        }
        Tensor::cat(parts, 1).swap_dims(1, 2)
    }

    /// # Shapes
    /// - images: `[B, C, H, W]` (values in `[0, 1]`) -> see [`PixelLogits`]
    pub fn forward(&self, images: Tensor<4>) -> PixelLogits {
        let x = self.neighbourhoods(images);
        let h = relu(self.second.forward(relu(self.first.forward(x))));
        PixelLogits {
            class: log_softmax(self.class.forward(h.clone()), 2),
            colour: log_softmax(self.colour.forward(h), 2),
        }
    }

    /// The (class, colour) pair scores of the view and of each cell of its
    /// 4x4 grid: the best pixel's `log p(class) + log p(colour)`, pair
    /// `(c, k)` at `c * K + k`, the whole view first (the order of
    /// [`crate::VisualEncoder`]'s tokens).
    ///
    /// # Shapes
    /// - images: `[B, C, H, W]`, `H` and `W` multiples of 4 -> `[B, 17, L * K]`
    pub fn pair_scores(&self, images: Tensor<4>) -> Tensor<3> {
        let [b, _, h, w] = images.dims();
        self.pool(self.forward(images), [b, h, w])
    }

    /// [`pair_scores`](Self::pair_scores) of [`forward`](Self::forward)'s
    /// output for images of `[B, ·, H, W]`.
    ///
    /// # Shapes
    /// - out: `[B, H * W, ·]` -> `[B, 17, L * K]`
    pub fn pool(&self, out: PixelLogits, [b, h, w]: [usize; 3]) -> Tensor<3> {
        let (l, k) = (self.classes(), self.colours());
        let p = l * k;
        let cls = out.class.narrow(2, 1, l).reshape([b, h * w, l, 1]);
        let col = out.colour.reshape([b, h * w, 1, k]);
        let joint = (cls + col).reshape([b, h * w, p]);
        let (sy, sx) = (h / GRID, w / GRID);
        // [B, H, W, P] -> max over each cell's rows, then over its columns.
        let rows = joint
            .reshape([b * GRID, sy, w * p])
            .max_dim(1)
            .reshape([b * GRID * GRID, sx, p])
            .max_dim(1)
            .reshape([b, GRID * GRID, p]);
        let global = rows.clone().max_dim(1);
        let z = Tensor::cat(vec![global, rows], 1);
        debug_assert_eq!(z.dims()[1], 1 + GRID * GRID);
        z
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::TensorData;

    fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
        t.into_data().convert::<f32>().try_to_vec().expect("f32")
    }

    #[test]
    fn a_neighbourhood_holds_the_pixels_around_it_and_zeros_outside() {
        let device = Device::flex();
        let det = PixelDetectorConfig::new(1, 2, 3)
            .with_radius(1)
            .with_dilations(vec![1])
            .init(&device);
        // One channel, 4x4, pixel (y, x) = 10 y + x.
        let v: Vec<f32> = (0..16).map(|i| (10 * (i / 4) + i % 4) as f32).collect();
        let x = Tensor::<4>::from_data(TensorData::new(v, [1, 1, 4, 4]), &device);
        let n = det.neighbourhoods(x);
        assert_eq!(n.dims(), [1, 16, 10]);
        let n = values(n);
        // Pixel (1, 2): rows 0..=2, columns 1..=3; then the mean, 16.5.
        assert_eq!(
            &n[6 * 10..7 * 10],
            &[1.0, 2.0, 3.0, 11.0, 12.0, 13.0, 21.0, 22.0, 23.0, 16.5]
        );
        // Pixel (0, 0): the row above and the column left are zeros.
        assert_eq!(
            &n[..10],
            &[0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 10.0, 11.0, 16.5]
        );
    }

    #[test]
    fn pair_scores_are_the_best_pixel_of_each_cell() {
        let device = Device::flex();
        device.seed(2);
        let det = PixelDetectorConfig::new(4, 2, 3).init(&device);
        let v: Vec<f32> = (0..2 * 4 * 8 * 8)
            .map(|i| ((i * 37) % 101) as f32 / 101.0)
            .collect();
        let x = Tensor::<4>::from_data(TensorData::new(v, [2, 4, 8, 8]), &device);
        let out = det.forward(x.clone());
        let z = det.pair_scores(x);
        assert_eq!(z.dims(), [2, 17, 6]);
        let (cls, col, z) = (values(out.class), values(out.colour), values(z));
        for b in 0..2 {
            for j in 0..16 {
                let (cy, cx) = (j / 4, j % 4);
                for c in 0..2 {
                    for k in 0..3 {
                        let mut best = f32::NEG_INFINITY;
                        for y in 2 * cy..2 * cy + 2 {
                            for x in 2 * cx..2 * cx + 2 {
                                let p = b * 64 + y * 8 + x;
                                best = best.max(cls[p * 3 + 1 + c] + col[p * 3 + k]);
                            }
                        }
                        let got = z[(b * 17 + 1 + j) * 6 + c * 3 + k];
                        assert!((got - best).abs() < 1e-5, "{b} {j} {c} {k}: {got} {best}");
                    }
                }
            }
            // The whole view's score is the best of its cells'.
            for q in 0..6 {
                let best = (0..16)
                    .map(|j| z[(b * 17 + 1 + j) * 6 + q])
                    .fold(f32::NEG_INFINITY, f32::max);
                assert_eq!(z[b * 17 * 6 + q], best);
            }
        }
    }
}
