//! The action loss `L_A` (eq. `training_objective`):
//!
//! ```text
//! L_A = E[ 1 − d̂ᵀ d + |Δρ̂ − Δρ| ]
//! ```

use burn::tensor::Tensor;

use crate::batch::LossBatch;
use crate::term::LossTerm;

/// `1 − d̂ᵀd` per sample, the direction part of `L_A`.
///
/// # Shapes
/// - output: `[N]`
fn cosine_gap(b: &LossBatch) -> Tensor<1> {
    let [n, _] = b.direction.dims();
    (b.direction.clone() * b.target_direction.clone())
        .sum_dim(1)
        .reshape([n])
        .neg()
        .add_scalar(1.0)
}

/// `L_A`: cosine term on the direction plus L1 on the magnitude.
#[derive(Debug, Clone, Copy, Default)]
pub struct ActionLoss;

impl LossTerm for ActionLoss {
    fn name(&self) -> &'static str {
        "action"
    }

    fn forward(&self, b: &LossBatch) -> Tensor<1> {
        let l1 = (b.magnitude.clone() - b.target_magnitude.clone()).abs();
        (cosine_gap(b) + l1).mean()
    }
}

/// The direction part of `L_A` alone, `E[1 − d̂ᵀ d]`: added to
/// [`crate::Objective::paper`] with a weight, it rebalances `L_A` towards
/// direction. `L_A`'s L1 magnitude term is in metres and outweighs its cosine
/// term several times once the steps' lengths are learnt, while a heading a
/// few degrees off is what takes a flight out of its street.
#[derive(Debug, Clone, Copy, Default)]
pub struct DirectionLoss;

impl LossTerm for DirectionLoss {
    fn name(&self) -> &'static str {
        "direction"
    }

    fn forward(&self, b: &LossBatch) -> Tensor<1> {
        cosine_gap(b).mean()
    }
}
