//! The trajectory encoder (Sec. 3.4, `e^traj_{<=t}`): the last `K` executed
//! positions expressed in the current body frame (`x` forward, `y` left, `z`
//! up, metres divided by `scale_m`), each embedded by a linear map plus a
//! learned slot embedding; shorter histories are padded at the front and
//! masked.

use burn::config::Config;
use burn::module::{Module, Param};
use burn::nn::{Initializer, Linear, LinearConfig};
use burn::tensor::{Bool, Device, Tensor, TensorData};

/// Configuration of the trajectory encoder.
#[derive(Config, Debug)]
pub struct TrajectoryEncoderConfig {
    /// Model width `d`.
    pub d_model: usize,
    /// Positions kept, `K`.
    #[config(default = 16)]
    pub max_points: usize,
    /// Metres per unit of the encoded coordinates.
    #[config(default = 50.0)]
    pub scale_m: f64,
}

/// Embeds body-frame trajectories.
#[derive(Module, Debug)]
pub struct TrajectoryEncoder {
    point: Linear,
    /// `[K, d]`.
    slots: Param<Tensor<2>>,
    max_points: usize,
    scale_m: f64,
}

impl TrajectoryEncoderConfig {
    /// Builds the encoder.
    pub fn init(&self, device: &Device) -> TrajectoryEncoder {
        TrajectoryEncoder {
            point: LinearConfig::new(3, self.d_model).init(device),
            slots: Initializer::Normal {
                mean: 0.0,
                std: 0.02,
            }
            .init([self.max_points, self.d_model], device),
            max_points: self.max_points,
            scale_m: self.scale_m,
        }
    }
}

/// The last `k` of `history` (world metres, oldest first, current last) in the
/// body frame of `(position, yaw_rad)`, front-padded: `k * 3` coordinates and
/// `k` padding flags (`true` = padding).
pub fn body_frame_history(
    history: &[[f64; 3]],
    position: [f64; 3],
    yaw_rad: f64,
    k: usize,
) -> (Vec<f64>, Vec<bool>) {
    let (s, c) = yaw_rad.sin_cos();
    let kept = &history[history.len().saturating_sub(k)..];
    let pad = k - kept.len();
    let mut coords = vec![0.0; 3 * pad];
    let mut mask = vec![true; pad];
    for p in kept {
        let d = [p[0] - position[0], p[1] - position[1], p[2] - position[2]];
        coords.extend([c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]]);
        mask.push(false);
    }
    (coords, mask)
}

impl TrajectoryEncoder {
    /// `K`.
    pub fn max_points(&self) -> usize {
        self.max_points
    }

    /// Tensors of a batch of histories: points `[B, K, 3]` (scaled) and padding `[B, K]`.
    pub fn batch(
        &self,
        histories: &[(Vec<f64>, Vec<bool>)],
        device: &Device,
    ) -> (Tensor<3>, Tensor<2, Bool>) {
        let b = histories.len();
        let k = self.max_points;
        let coords: Vec<f32> = histories
            .iter()
            .flat_map(|(c, _)| c.iter().map(|v| (v / self.scale_m) as f32))
            .collect();
        let mask: Vec<bool> = histories
            .iter()
            .flat_map(|(_, m)| m.iter().copied())
            .collect();
        (
            Tensor::from_data(TensorData::new(coords, [b, k, 3]), device),
            crate::mask::mask(&mask, [b, k], device),
        )
    }

    /// One token per kept position; padded slots are zero.
    ///
    /// # Shapes
    /// - points: `[B, K, 3]`, padding: `[B, K]` -> `[B, K, d]`
    pub fn forward(&self, points: Tensor<3>, padding: Tensor<2, Bool>) -> Tensor<3> {
        let [b, k, _] = points.dims();
        let x = self.point.forward(points) + self.slots.val().unsqueeze::<3>().repeat_dim(0, b);
        let keep = padding.bool_not().float().reshape([b, k, 1]);
        x * keep
    }
}
