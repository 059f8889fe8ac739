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
        let [b, _, l, _] = x.dims();
        self.rotation(b, l, None).rotate(x)
    }

    /// Rotates at explicit positions (padding skipped, so padded and unpadded
    /// sequences see the same relative positions).
    ///
    /// # Shapes
    /// - x: `[B, H, L, head_dim]`, positions: `[B, L]` -> `[B, H, L, head_dim]`
    pub fn apply_at(&self, x: Tensor<4>, positions: Tensor<2, Int>) -> Tensor<4> {
        let [b, _, l, _] = x.dims();
        self.rotation(b, l, Some(&positions)).rotate(x)
    }

    /// The tables of one forward pass: the first `l` positions, or the
    /// given per-token positions, gathered once so that every layer's
    /// queries and keys reuse them.
    ///
    /// # Shapes
    /// - positions: `[B, L]` (or `None`: `0..L` for every sample) ->
    ///   tables `[B, 1, L, head_dim]` (`[1, 1, L, head_dim]` for `None`)
    pub fn rotation(&self, b: usize, l: usize, positions: Option<&Tensor<2, Int>>) -> Rotation {
        let d = self.cos.dims()[1];
        let (cos, sin) = match positions {
            None => (
                self.cos.clone().narrow(0, 0, l).unsqueeze::<4>(),
                self.sin.clone().narrow(0, 0, l).unsqueeze::<4>(),
            ),
            Some(p) => {
                let idx = p.clone().reshape([b * l]);
                (
                    self.cos
                        .clone()
                        .select(0, idx.clone())
                        .reshape([b, 1, l, d]),
                    self.sin.clone().select(0, idx).reshape([b, 1, l, d]),
                )
            }
        };
        // rotate_half(x) * sin = swap_halves(x) * [-sin_lo, sin_hi]: the
        // sign goes into the table once instead of a negation per rotation.
        let sin = Tensor::cat(
            vec![
                sin.clone().narrow(3, 0, d / 2).neg(),
                sin.narrow(3, d / 2, d / 2),
            ],
            3,
        );
        Rotation { cos, sin }
    }
}

/// The rotary tables of one forward pass ([`Rope::rotation`]): `x' = x cos +
/// swap_halves(x) sin`, with the sign of `rotate_half` folded into `sin`.
#[derive(Debug, Clone)]
pub struct Rotation {
    /// `[B or 1, 1, L, head_dim]`.
    cos: Tensor<4>,
    /// `[B or 1, 1, L, head_dim]`, the first half negated.
    sin: Tensor<4>,
}

impl Rotation {
    /// The same rotation followed by a scaling by `factor` (folded into the
    /// tables: the attention's `1 / sqrt(head_dim)` applied to the queries'
    /// `L x head_dim` entries instead of the `L x L` scores).
    pub fn scaled(&self, factor: f64) -> Self {
        Self {
            cos: self.cos.clone().mul_scalar(factor),
            sin: self.sin.clone().mul_scalar(factor),
        }
    }

    /// Rotates queries or keys.
    ///
    /// # Shapes
    /// - x: `[B, H, L, head_dim]` -> `[B, H, L, head_dim]`
    pub fn rotate(&self, x: Tensor<4>) -> Tensor<4> {
        let d = x.dims()[3];
        let lo = x.clone().narrow(3, 0, d / 2);
        let hi = x.clone().narrow(3, d / 2, d / 2);
        x * self.cos.clone() + Tensor::cat(vec![hi, lo], 3) * self.sin.clone()
    }
}
