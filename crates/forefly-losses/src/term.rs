//! Loss terms as types ([`LossTerm`]), each value logged apart.

use burn::tensor::Tensor;

use crate::batch::LossBatch;

/// One term of the objective.
pub trait LossTerm: Send + Sync {
    /// Its name in logs (`"world"`, `"action"`).
    fn name(&self) -> &'static str;
    /// The scalar value on a batch.
    ///
    /// # Shapes
    /// - output: `[1]`
    fn forward(&self, batch: &LossBatch) -> Tensor<1>;

    /// How many of a batch's samples this term is a mean over, given the
    /// batch's `counts`: all of them unless the term averages over fewer
    /// (samples with latent targets, say). [`crate::Objective::forward_part`]
    /// weights a part of a batch by it.
    fn counted(&self, counts: BatchCounts) -> usize {
        counts.samples
    }
}

/// The value of one term, for logging.
#[derive(Debug, Clone)]
pub struct TermValue {
    /// Term name.
    pub name: &'static str,
    /// Its weight in the total.
    pub weight: f64,
    /// Its unweighted value, `[1]`.
    pub value: Tensor<1>,
}

/// Sample counts of a batch, or of the part of one that a replica takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct BatchCounts {
    /// Samples.
    pub samples: usize,
    /// Samples with latent targets (`has_targets` = 1).
    pub with_targets: usize,
}
