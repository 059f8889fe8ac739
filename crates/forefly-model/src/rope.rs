//! Rotary position embedding in Hugging Face Llama's "rotate half" form:
//!
//! ```text
//! inv_freq_i = theta^(-2i / d_head),  i < d_head / 2
//! x' = x * cos(p inv_freq) + rotate_half(x) * sin(p inv_freq),  rotate_half([a, b]) = [-b, a]
//! ```
//! (burn's `RotaryEncoding` rotates interleaved pairs instead, which does not
//! match checkpoints trained with the half split.)

use burn::module::Module;
use burn::tensor::{Device, Int, Tensor, TensorData};

/// Precomputed cosine and sine tables.
#[derive(Module, Debug)]
pub struct Rope {
    /// `[max_seq_len, head_dim]`.
    cos: Tensor<2>,
    /// `[max_seq_len, head_dim]`.
    sin: Tensor<2>,
}

impl Rope {
    /// Tables for `max_seq_len` positions of `head_dim` (even) with base `theta`.
    pub fn new(max_seq_len: usize, head_dim: usize, theta: f64, device: &Device) -> Self {
        let half = head_dim / 2;
        let (mut cos, mut sin) = (
            Vec::with_capacity(max_seq_len * head_dim),
            Vec::with_capacity(max_seq_len * head_dim),
        );
        for p in 0..max_seq_len {
            for k in 0..head_dim {
                // Same rounding as transformers: inv_freq in f32, angle in f32.
                let inv = 1.0f32 / (theta.powf((2 * (k % half)) as f64 / head_dim as f64) as f32);
                let a = p as f32 * inv;
                cos.push(a.cos());
                sin.push(a.sin());
            }
        }
        Self {
            cos: Tensor::from_data(TensorData::new(cos, [max_seq_len, head_dim]), device),
            sin: Tensor::from_data(TensorData::new(sin, [max_seq_len, head_dim]), device),
        }
    }

    /// Rotates queries or keys.
    ///
    /// # Shapes
    /// - x: `[B, H, L, head_dim]` -> `[B, H, L, head_dim]`
    pub fn apply(&self, x: Tensor<4>) -> Tensor<4> {
        let l = x.dims()[2];
        let cos = self.cos.clone().narrow(0, 0, l).unsqueeze::<4>();
        let sin = self.sin.clone().narrow(0, 0, l).unsqueeze::<4>();
        Self::rotate(x, cos, sin)
    }

    /// Rotates at explicit positions (padding skipped, so padded and unpadded
    /// sequences see the same relative positions).
    ///
    /// # Shapes
    /// - x: `[B, H, L, head_dim]`, positions: `[B, L]` -> `[B, H, L, head_dim]`
    pub fn apply_at(&self, x: Tensor<4>, positions: Tensor<2, Int>) -> Tensor<4> {
        let [b, _, l, d] = x.dims();
        let idx = positions.reshape([b * l]);
        let cos = self
            .cos
            .clone()
            .select(0, idx.clone())
            .reshape([b, 1, l, d]);
        let sin = self.sin.clone().select(0, idx).reshape([b, 1, l, d]);
        Self::rotate(x, cos, sin)
    }

    fn rotate(x: Tensor<4>, cos: Tensor<4>, sin: Tensor<4>) -> Tensor<4> {
        let d = x.dims()[3];
        let a = x.clone().narrow(3, 0, d / 2);
        let b = x.clone().narrow(3, d / 2, d / 2);
        let rotated = Tensor::cat(vec![b.neg(), a], 3);
        x * cos + rotated * sin
    }
}
