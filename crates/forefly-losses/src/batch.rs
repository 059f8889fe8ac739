//! What the loss terms read: predictions, targets and per-sample validity.

use burn::tensor::Tensor;

/// One batch of predictions and labels (`B` samples).
#[derive(Debug, Clone)]
pub struct LossBatch {
    /// Predicted proximal latent `Ẑ^p_{t+1}`, `[B, N_p, d]`.
    pub z_proximal: Tensor<3>,
    /// Target `ψ(o_{t+1})`, `[B, N_p, d]` (detached by the loss).
    pub target_proximal: Tensor<3>,
    /// Predicted route-critical latent `Ẑ^c_{t+κ_t}`, `[B, N_c, d]`.
    pub z_route: Tensor<3>,
    /// Target `ψ(o_{a_t^+})`, `[B, N_c, d]` (detached by the loss).
    pub target_route: Tensor<3>,
    /// 1 where the sample has latent targets, 0 at terminal (stop) samples, `[B]`.
    pub has_targets: Tensor<1>,
    /// Predicted unit direction `d̂`, `[B, 3]`.
    pub direction: Tensor<2>,
    /// Label direction `d`, `[B, 3]`.
    pub target_direction: Tensor<2>,
    /// Predicted magnitude `Δρ̂`, `[B]`.
    pub magnitude: Tensor<1>,
    /// Label magnitude `Δρ`, `[B]`.
    pub target_magnitude: Tensor<1>,
    /// The grounding head's logits that the target is below, `[B]`
    /// (`None`: a network without one).
    pub target_logit: Option<Tensor<1>>,
    /// 1 where the target is below the UAV (in the down camera's view),
    /// else 0, `[B]` (`None`: not labelled).
    pub target_below: Option<Tensor<1>>,
    /// The class the grounding head reads in the instruction, logits
    /// `[B, C]` (`None`: no head).
    pub class_logits: Option<Tensor<2>>,
    /// The colour it reads, logits `[B, K]` (`None`: no head).
    pub colour_logits: Option<Tensor<2>>,
    /// The target's class, one-hot `[B, C]`; a row of zeros where it is not
    /// known (`None`: not labelled).
    pub target_class: Option<Tensor<2>>,
    /// The target's colour, one-hot `[B, K]`, zeros where not known.
    pub target_colour: Option<Tensor<2>>,
}
