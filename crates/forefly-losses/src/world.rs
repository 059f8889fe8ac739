//! The world loss `L_W` (eq. `training_objective`):
//!
//! ```text
//! L_W = E[ Σ_{h ∈ {p, c}} 1/(N_h d) ‖Ẑ^h − ψ(o_{t+δ_h})‖_F² ],   δ_p = 1, δ_c = κ_t
//! ```
//! Targets are detached (the encoder ψ is frozen, so L_W cannot collapse),
//! and terminal samples, which have no future, do not count.

use burn::tensor::Tensor;

use crate::batch::LossBatch;
use crate::term::LossTerm;

/// `L_W`, both horizons.
#[derive(Debug, Clone, Copy, Default)]
pub struct WorldLoss;

/// `1/(N d) ‖pred − sg(target)‖_F²` per sample, averaged over the samples
/// with targets.
///
/// # Shapes
/// - pred, target: `[B, N, d]`; valid: `[B]` -> `[1]`
pub fn horizon_loss(pred: Tensor<3>, target: Tensor<3>, valid: Tensor<1>) -> Tensor<1> {
    let [b, n, d] = pred.dims();
    let per_sample = (pred - target.detach())
        .square()
        .reshape([b, n * d])
        .mean_dim(1)
        .reshape([b]);
    let count = valid.clone().sum().clamp_min(1.0);
    (per_sample * valid).sum() / count
}

impl LossTerm for WorldLoss {
    fn name(&self) -> &'static str {
        "world"
    }

    /// A mean over the samples with latent targets.
    fn counted(&self, counts: crate::BatchCounts) -> usize {
        counts.with_targets
    }

    fn forward(&self, b: &LossBatch) -> Tensor<1> {
        horizon_loss(
            b.z_proximal.clone(),
            b.target_proximal.clone(),
            b.has_targets.clone(),
        ) + horizon_loss(
            b.z_route.clone(),
            b.target_route.clone(),
            b.has_targets.clone(),
        )
    }
}
