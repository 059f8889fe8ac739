//! The grounding head's terms (issue 17): the binary cross-entropy between
//! the network's logit that the target is below the UAV and the label of the
//! ideal detector (the target's centre inside the down camera's view), and
//! the cross-entropy of the class and colour it reads in the instruction
//! against the target's.
//!
//! The labels come from the target, as every action label does (the
//! expert's); they are training signals only. The policy flown reads no
//! such input at the default landing-notice level.

use burn::tensor::Tensor;
use burn::tensor::activation::{log_softmax, softplus};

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

/// `−Σ_i [log p_cls(c_i) + log p_col(k_i)] / n`: the cross-entropy of the
/// class and the colour the grounding head reads in each instruction against
/// the target's (nats), over the `n` samples whose target is known; 0 where
/// the batch has no head or no labels.
pub struct PhraseLoss;

impl LossTerm for PhraseLoss {
    fn name(&self) -> &'static str {
        "phrase"
    }

    fn forward(&self, b: &LossBatch) -> Tensor<1> {
        match (
            &b.class_logits,
            &b.colour_logits,
            &b.target_class,
            &b.target_colour,
        ) {
            (Some(zc), Some(zk), Some(c), Some(k)) => {
                let known = c.clone().sum().clamp_min(1.0);
                let nll = (log_softmax(zc.clone(), 1) * c.clone()).sum()
                    + (log_softmax(zk.clone(), 1) * k.clone()).sum();
                nll.neg() / known
            }
            _ => Tensor::zeros([1], &b.magnitude.device()),
        }
    }
}
