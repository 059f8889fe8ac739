//! The target probe's term (issue 17): the binary cross-entropy between the
//! network's logit that the target is below the UAV and the label of the
//! ideal detector (the target's centre inside the down camera's view).
//!
//! The label is computed from the target's true position, as every action
//! label is (the expert's); it is a training signal only. The policy flown
//! reads no such input at the default landing-notice level.

use burn::tensor::Tensor;
use burn::tensor::activation::softplus;

use crate::batch::LossBatch;
use crate::term::LossTerm;

/// `mean_i [softplus(s_i) − y_i s_i]`: binary cross-entropy with logits `s`
/// and labels `y ∈ {0, 1}` (nats); 0 where the batch has no probe or no
/// labels.
pub struct TargetBelowLoss;

impl LossTerm for TargetBelowLoss {
    fn name(&self) -> &'static str {
        "target_below"
    }

    fn forward(&self, b: &LossBatch) -> Tensor<1> {
        match (&b.target_logit, &b.target_below) {
            (Some(s), Some(y)) => (softplus(s.clone(), 1.0) - y.clone() * s.clone()).mean(),
            _ => Tensor::zeros([1], &b.magnitude.device()),
        }
    }
}
