//! The training objective: a weighted sum of loss terms (eq.
//! `training_objective`: `L = L_W + L_A` for the paper's).

use burn::tensor::Tensor;

use crate::action::ActionLoss;
use crate::batch::LossBatch;
use crate::term::{BatchCounts, LossTerm, TermValue};
use crate::world::WorldLoss;

/// A weighted sum of terms: `L = Σ_k w_k L_k`.
pub struct Objective {
    terms: Vec<(f64, Box<dyn LossTerm>)>,
}

impl Objective {
    /// An empty objective.
    pub fn new() -> Self {
        Self { terms: Vec::new() }
    }

    /// The paper's objective, `L = L_W + L_A` (eq. `training_objective`).
    pub fn paper() -> Self {
        Self::new().with(1.0, WorldLoss).with(1.0, ActionLoss)
    }

    /// Adds a term with a weight.
    pub fn with(mut self, weight: f64, term: impl LossTerm + 'static) -> Self {
        self.terms.push((weight, Box::new(term)));
        self
    }

    /// The total and each term's unweighted value.
    ///
    /// # Shapes
    /// - total: `[1]`
    pub fn forward(&self, batch: &LossBatch) -> (Tensor<1>, Vec<TermValue>) {
        self.compose(batch, |_| None)
    }

    /// The objective of `part` of a batch whose whole has `whole` counts,
    /// so that the parts' results add up to [`Objective::forward`] of the
    /// whole batch: each term (a mean over its [`LossTerm::counted`]
    /// samples) is scaled by its part's share `counted(part) /
    /// counted(whole)`. The term values returned are those scaled shares,
    /// which add up across parts to the whole batch's values. Data-parallel
    /// replicas each call this on their part and sum the gradients.
    pub fn forward_part(
        &self,
        batch: &LossBatch,
        part: BatchCounts,
        whole: BatchCounts,
    ) -> (Tensor<1>, Vec<TermValue>) {
        // A part with none of the term's samples has value 0 (the terms
        // clamp their denominators), so its share 0 is exact too.
        self.compose(batch, |term| {
            Some(term.counted(part) as f64 / term.counted(whole).max(1) as f64)
        })
    }

    /// `Σ_k w_k s_k L_k` with each term's value scaled by `scale(term)`
    /// (`None`: unscaled, no extra op), and the scaled values.
    fn compose(
        &self,
        batch: &LossBatch,
        scale: impl Fn(&dyn LossTerm) -> Option<f64>,
    ) -> (Tensor<1>, Vec<TermValue>) {
        let mut values = Vec::with_capacity(self.terms.len());
        let mut total: Option<Tensor<1>> = None;
        for (weight, term) in &self.terms {
            let value = term.forward(batch);
            let value = match scale(term.as_ref()) {
                Some(s) => value.mul_scalar(s),
                None => value,
            };
            let weighted = value.clone().mul_scalar(*weight);
            total = Some(match total {
                Some(t) => t + weighted,
                None => weighted,
            });
            values.push(TermValue {
                name: term.name(),
                weight: *weight,
                value,
            });
        }
        let total = total.unwrap_or_else(|| Tensor::zeros([1], &batch.magnitude.device()));
        (total, values)
    }
}

impl Default for Objective {
    fn default() -> Self {
        Self::paper()
    }
}
