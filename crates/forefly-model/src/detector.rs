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
//! or, with `mean_pool` (the run's default since history 31), each cell's
//! landmark presence times its landmark pixels' mean pair probability,
//! `w_p = 1 − p(none)_p`:
//!
//! ```text
//! z_{j,(c,k)} = log( max_{p ∈ j} w_p · Σ_{p ∈ j} p(1+c)_p p(k)_p / Σ_{p ∈ j} w_p )
//! ```
//!
//! so the object's pixels vote: with the best pixel, one end of a bus
//! called "car" was enough to call the cell a car (history 30's false calls
//! were mostly another class of the right colour). With `ray_fov_deg` the
//! depth channel (distance along each pixel's ray) is first turned into the
//! depth along the optical axis, and `coordinates` adds the pixel's place.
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
use burn::tensor::{DType, Device, Tensor, TensorData};

use crate::cpu_kernels::{host, on_cpu};
use crate::neighbourhood;

/// Whether `t` is an untracked `f32` tensor of a CPU backend (its values in
/// host memory).
fn host_f32<const D: usize>(t: &Tensor<D>) -> bool {
    !t.is_tracked() && t.dtype() == DType::F32 && on_cpu(&t.device())
}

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
    /// The camera's full field of view (degrees), when the depth channel is
    /// the distance along each pixel's ray (the built-in world's, and
    /// AirSim's `DepthPerspective`): the detector then reads the depth along
    /// the optical axis, `d cos θ_p`, so the ground of a down view is at the
    /// same depth in its corners as under the camera (at 45 degrees off the
    /// axis a ray's ground is 1.4 times further) and an object's relative
    /// depth is its height above its ground anywhere in the view. `None`:
    /// the depth as given (a planar depth camera).
    #[config(default = "None")]
    pub ray_fov_deg: Option<f64>,
    /// Whether each pixel's place in the view (`u`, `v` in `[-1, 1]`, the
    /// centre 0) enters too: towards the view's edges the cameras see the
    /// sides of what stands up, and a car looks longer there.
    #[config(default = false)]
    pub coordinates: bool,
    /// How a cell's pair score is pooled: `false`, its best pixel's; `true`,
    /// the cell's landmark presence (its most likely landmark pixel's
    /// `1 - p(none)`) times the mean pair probability of its landmark
    /// pixels (each weighted by its `1 - p(none)`), so one wrongly called
    /// pixel at an object's end does not name the whole object.
    #[config(default = false)]
    pub mean_pool: bool,
}

impl PixelDetectorConfig {
    /// Builds the detector on `device`.
    pub fn init(&self, device: &Device) -> PixelDetector {
        let side = 2 * self.radius + 1;
        let dilations: Vec<usize> = self.dilations.iter().map(|&d| d.max(1)).collect();
        let samples = side * side * dilations.len().max(1);
        let relative = if self.channels >= 4 { samples } else { 0 };
        let places = if self.coordinates { 2 } else { 0 };
        let inputs = self.channels * (samples + 1) + relative + places;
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
            ray_tan: self
                .ray_fov_deg
                .map_or(0.0, |f| (f.to_radians() / 2.0).tan()),
            places,
            mean_pool: usize::from(self.mean_pool),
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
    /// `tan` of half the field of view when the depth is along rays, else 0.
    ray_tan: f64,
    /// 2 when the pixel's coordinates enter, else 0.
    places: usize,
    /// 1 for the landmark-weighted mean pooling, 0 for the best pixel.
    mean_pool: usize,
}

/// Each pixel's `(u, v)` in `[-1, 1]` (its centre's place on the image
/// plane over the half width: column, then row) for an `h x w` view.
fn pixel_places(h: usize, w: usize) -> Vec<[f64; 2]> {
    (0..h * w)
        .map(|k| {
            let (i, j) = (k / w, k % w);
            [
                2.0 * (j as f64 + 0.5) / w as f64 - 1.0,
                2.0 * (i as f64 + 0.5) / h as f64 - 1.0,
            ]
        })
        .collect()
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
    /// The field of view (degrees) its depth channel is read along rays
    /// of, `None` for a planar depth: the down view it was trained on.
    pub fn ray_fov_deg(&self) -> Option<f64> {
        (self.ray_tan > 0.0).then(|| 2.0 * self.ray_tan.atan().to_degrees())
    }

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
    /// depth neighbourhood minus the pixel's depth, in metres (the depth
    /// along the optical axis where the config gives a ray camera's field of
    /// view); then, where configured, the pixel's `(u, v)`.
    ///
    /// # Shapes
    /// - images: `[B, C, H, W]` -> `[B, H * W, N]`, `N = C (2r+1)² D + C`
    ///   (`+ (2r+1)² D` with four channels; `D` dilations; `+ 2` with the
    ///   coordinates)
    pub fn neighbourhoods(&self, images: Tensor<4>) -> Tensor<3> {
        let [_, c, h, w] = images.dims();
        let places = pixel_places(h, w);
        let cos = self.ray_cosines(c, [h, w], &places);
        if host_f32(&images) {
            self.host_neighbourhoods(images, cos, places)
        } else {
            self.tensor_neighbourhoods(images, cos, places)
        }
    }

    /// `cos θ_p` of each pixel's ray (square pixels on the image plane),
    /// when the depth channel (of `c >= 4`) is along rays.
    fn ray_cosines(&self, c: usize, [h, w]: [usize; 2], places: &[[f64; 2]]) -> Option<Vec<f32>> {
        (c >= 4 && self.ray_tan > 0.0).then(|| {
            let t = self.ray_tan;
            let aspect = h as f64 / w as f64;
            places
                .iter()
                .map(|&[u, v]| {
                    (1.0 / (1.0 + (u * t).powi(2) + (v * t * aspect).powi(2)).sqrt()) as f32
                })
                .collect()
        })
    }

    /// [`neighbourhoods`](Self::neighbourhoods) by tensor ops (any device).
    fn tensor_neighbourhoods(
        &self,
        images: Tensor<4>,
        cos: Option<Vec<f32>>,
        places: Vec<[f64; 2]>,
    ) -> Tensor<3> {
        let [b, c, h, w] = images.dims();
        let device = images.device();
        let images = if let Some(cos) = cos {
            let cos = Tensor::<4>::from_data(TensorData::new(cos, [1, 1, h, w]), &device);
            let depth = images.clone().narrow(1, 3, 1) * cos;
            let mut parts = vec![images.clone().narrow(1, 0, 3), depth];
            if c > 4 {
                parts.push(images.narrow(1, 4, c - 4));
            }
            Tensor::cat(parts, 1)
        } else {
            images
        };
        let r = self.radius;
        let side = 2 * r + 1;
        let pad = r * self.dilations.iter().copied().max().unwrap_or(1);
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
        if self.places > 0 {
            let uv: Vec<f32> = (0..2)
                .flat_map(|a| places.iter().map(move |p| p[a] as f32))
                .collect();
            parts.push(
                Tensor::<3>::from_data(TensorData::new(uv, [1, 2, h * w]), &device)
                    .repeat_dim(0, b),
            );
        }
        Tensor::cat(parts, 1).swap_dims(1, 2)
    }

    /// [`neighbourhoods`](Self::neighbourhoods) gathered in host memory
    /// ([`crate::neighbourhood`]): the same values, one pass.
    fn host_neighbourhoods(
        &self,
        images: Tensor<4>,
        cos: Option<Vec<f32>>,
        places: Vec<[f64; 2]>,
    ) -> Tensor<3> {
        let [b, c, h, w] = images.dims();
        let device = images.device();
        let mut values = host(images);
        if let Some(cos) = &cos {
            for view in values.chunks_exact_mut(c * h * w) {
                for (d, k) in view[3 * h * w..4 * h * w].iter_mut().zip(cos) {
                    *d *= k;
                }
            }
        }
        // The channel means as the tensor path computes them (burn's
        // `mean_dim`), so they agree bit for bit.
        let means = host(
            Tensor::<3>::from_data(TensorData::new(values.clone(), [b, c, h * w]), &device)
                .mean_dim(2),
        );
        let layout = neighbourhood::Layout {
            radius: self.radius,
            dilations: &self.dilations,
            depth_range_m: self.depth_range_m as f32,
            relative_m: RELATIVE_DEPTH_M as f32,
            places: (self.places > 0).then_some(places),
        };
        neighbourhood::rows(&values, &means, [b, c, h, w], &layout, &device)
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
        if b > 1 && host_f32(&images) {
            // Untracked on a CPU: one view at a time, so its pixel rows
            // (2.4 MB at 48 x 48) and hidden layers stay in the caches
            // between the gather and the matrix products (a batch of 32 down
            // views was 75 MB of rows written, then read back from memory).
            // A pixel row's products do not depend on how many rows are
            // multiplied with it, so the scores are the batch's bit for bit
            // (a test below; every episode of an evaluation flight the
            // same); `ψ` of a closed-loop step about 10 % faster
            // (docs/history/36).
            let views: Vec<Tensor<3>> = (0..b)
                .map(|k| self.pool(self.forward(images.clone().narrow(0, k, 1)), [1, h, w]))
                .collect();
            return Tensor::cat(views, 0);
        }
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
        if self.mean_pool > 0 {
            return self.mean_pooled(out, [b, h, w]);
        }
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

    /// The landmark-weighted mean pooling (`mean_pool`): per cell `j`,
    /// `log( max_p w_p · Σ_p p(c)_p p(k)_p / Σ_p w_p )`, `w_p = 1 − p(none)_p`;
    /// the view's score is its best cell's.
    ///
    /// # Shapes
    /// - out: `[B, H * W, ·]` -> `[B, 17, L * K]`
    fn mean_pooled(&self, out: PixelLogits, [b, h, w]: [usize; 3]) -> Tensor<3> {
        let (l, k) = (self.classes(), self.colours());
        let p = l * k;
        let (sy, sx) = (h / GRID, w / GRID);
        // Σ_{p ∈ j} p(1+c)_p p(k)_p for every pair at once: per cell, the
        // product of its pixels' class and colour probabilities,
        // [L, pixels] x [pixels, K] (L + K exponentials a pixel, not L K).
        let by_cell = |t: Tensor<3>, q: usize| {
            t.reshape([b, GRID, sy, GRID, sx * q])
                .swap_dims(2, 3)
                .reshape([b * GRID * GRID, sy * sx, q])
        };
        let probs = out.class.exp();
        let cls = by_cell(probs.clone().narrow(2, 1, l), l);
        let col = by_cell(out.colour.exp(), k);
        let sums = cls.swap_dims(1, 2).matmul(col).reshape([b, GRID * GRID, p]);
        let weight = probs.narrow(2, 0, 1).neg().add_scalar(1.0).clamp_min(1e-6);
        // [B, H, W, Q] -> each cell's rows, then its columns.
        let cells = |t: Tensor<3>, q: usize, max: bool| {
            let t = t.reshape([b * GRID, sy, w * q]);
            let t = if max { t.max_dim(1) } else { t.sum_dim(1) };
            let t = t.reshape([b * GRID * GRID, sx, q]);
            let t = if max { t.max_dim(1) } else { t.sum_dim(1) };
            t.reshape([b, GRID * GRID, q])
        };
        let presence = cells(weight.clone(), 1, true);
        let mass = cells(weight, 1, false);
        let z = (sums * presence / mass).clamp(1e-12, 1.0).log();
        let global = z.clone().max_dim(1);
        Tensor::cat(vec![global, z], 1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
        t.into_data().convert::<f32>().try_to_vec().expect("f32")
    }

    /// Scored one view at a time (the untracked CPU path), a batch of down
    /// views gets the scores of the whole batch in one pass, bit for bit, at
    /// the default run's sizes (48 x 48 RGB-D views, 7 classes, 8 colours,
    /// ray depth, pixel places, mean pooling) and at another.
    #[test]
    fn views_scored_one_at_a_time_are_the_batch_bit_for_bit() {
        let device = Device::flex();
        for (side, mean_pool) in [(48, true), (20, false)] {
            let det = PixelDetectorConfig::new(4, 7, 8)
                .with_ray_fov_deg(Some(90.0))
                .with_coordinates(true)
                .with_mean_pool(mean_pool)
                .init(&device);
            let b = 5;
            let n = b * 4 * side * side;
            // Blocky scenes, so some pixels look like landmarks.
            let v: Vec<f32> = (0..n)
                .map(|i| {
                    let (y, x) = ((i / side) % side, i % side);
                    (((y / 3 * 7 + x / 4 * 13 + i / (side * side) * 5) % 17) as f32) / 17.0
                })
                .collect();
            let images = Tensor::<4>::from_data(TensorData::new(v, [b, 4, side, side]), &device);
            let batch = det.pool(det.forward(images.clone()), [b, side, side]);
            let views = det.pair_scores(images);
            assert_eq!(views.dims(), batch.dims());
            let (views, batch) = (values(views), values(batch));
            assert!(
                views
                    .iter()
                    .zip(&batch)
                    .all(|(a, b)| a.to_bits() == b.to_bits()),
                "side {side}"
            );
        }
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
    fn host_neighbourhoods_are_the_tensor_ops_bit_for_bit() {
        let device = Device::flex();
        for (c, ray, places, dilations) in [
            (4, Some(90.0), true, vec![1, 3]),
            (4, None, false, vec![2]),
            (3, Some(90.0), true, vec![1, 3]),
            (5, Some(60.0), false, vec![1]),
        ] {
            let det = PixelDetectorConfig::new(c, 2, 3)
                .with_dilations(dilations)
                .with_ray_fov_deg(ray)
                .with_coordinates(places)
                .init(&device);
            let (b, h, w) = (2, 8, 12);
            let v: Vec<f32> = (0..b * c * h * w)
                .map(|i| ((i * 7919) % 1009) as f32 / 1009.0)
                .collect();
            let x = Tensor::<4>::from_data(TensorData::new(v, [b, c, h, w]), &device);
            let pl = pixel_places(h, w);
            let cos = det.ray_cosines(c, [h, w], &pl);
            let host = det.neighbourhoods(x.clone());
            let ops = det.tensor_neighbourhoods(x, cos, pl);
            assert_eq!(host.dims(), ops.dims());
            let (a, o) = (values(host), values(ops));
            assert!(
                a.iter().zip(&o).all(|(p, q)| p.to_bits() == q.to_bits()),
                "{c} channels"
            );
        }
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

    /// With a ray camera's field of view the depth is taken along the
    /// optical axis (`d cos θ`, here `θ` of the pixel centres of a 2x2 view
    /// at 90 degrees: `cos θ = 1 / √1.5`), and the coordinates come last.
    #[test]
    fn ray_depth_is_read_along_the_axis_and_the_coordinates_come_last() {
        let device = Device::flex();
        let det = PixelDetectorConfig::new(4, 2, 3)
            .with_radius(0)
            .with_dilations(vec![1])
            .with_ray_fov_deg(Some(90.0))
            .with_coordinates(true)
            .init(&device);
        // RGB 0.1, 0.2, 0.3 and depth 0.5 (50 m along each ray) everywhere.
        let v: Vec<f32> = [0.1f32, 0.2, 0.3, 0.5]
            .iter()
            .flat_map(|&c| [c; 4])
            .collect();
        let x = Tensor::<4>::from_data(TensorData::new(v, [1, 4, 2, 2]), &device);
        let n = det.neighbourhoods(x);
        // 4 samples, 4 means, 1 relative depth, u and v.
        assert_eq!(n.dims(), [1, 4, 11]);
        let n = values(n);
        let d = 0.5 / 1.5f32.sqrt();
        for (k, (u, v)) in [(-0.5, -0.5), (0.5, -0.5), (-0.5, 0.5), (0.5, 0.5)]
            .into_iter()
            .enumerate()
        {
            let want = [0.1, 0.2, 0.3, d, 0.1, 0.2, 0.3, d, 0.0, u, v];
            for (got, want) in n[11 * k..11 * (k + 1)].iter().zip(want) {
                assert!((got - want).abs() < 1e-6, "pixel {k}: {got} against {want}");
            }
        }
    }

    /// The mean pooling against a hand loop: per cell, the best landmark
    /// presence times the presence-weighted mean pair probability.
    #[test]
    fn mean_pooled_scores_weigh_each_cells_landmark_pixels() {
        let device = Device::flex();
        device.seed(3);
        let det = PixelDetectorConfig::new(4, 2, 3)
            .with_mean_pool(true)
            .init(&device);
        let v: Vec<f32> = (0..4 * 8 * 8)
            .map(|i| ((i * 53) % 97) as f32 / 97.0)
            .collect();
        let x = Tensor::<4>::from_data(TensorData::new(v, [1, 4, 8, 8]), &device);
        let out = det.forward(x.clone());
        let z = values(det.pair_scores(x));
        let (cls, col) = (values(out.class), values(out.colour));
        let mut best_cell = [f32::NEG_INFINITY; 6];
        for j in 0..16 {
            let (cy, cx) = (j / 4, j % 4);
            let pixels: Vec<usize> = (2 * cy..2 * cy + 2)
                .flat_map(|y| (2 * cx..2 * cx + 2).map(move |x| y * 8 + x))
                .collect();
            let w = |p: usize| (1.0 - cls[p * 3].exp()).max(1e-6);
            let presence = pixels.iter().map(|&p| w(p)).fold(0.0, f32::max);
            let mass: f32 = pixels.iter().map(|&p| w(p)).sum();
            for c in 0..2 {
                for k in 0..3 {
                    let sum: f32 = pixels
                        .iter()
                        .map(|&p| (cls[p * 3 + 1 + c] + col[p * 3 + k]).exp())
                        .sum();
                    let want = (sum * presence / mass).clamp(1e-12, 1.0).ln();
                    let got = z[(1 + j) * 6 + c * 3 + k];
                    assert!((got - want).abs() < 1e-4, "{j} {c} {k}: {got} {want}");
                    best_cell[c * 3 + k] = best_cell[c * 3 + k].max(got);
                }
            }
        }
        assert_eq!(&z[..6], &best_cell);
    }
}
