//! Loss terms as types and their weighted composition.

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
        Self::new()
            .with(1.0, crate::WorldLoss)
            .with(1.0, crate::ActionLoss)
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
        let mut values = Vec::with_capacity(self.terms.len());
        let mut total: Option<Tensor<1>> = None;
        for (weight, term) in &self.terms {
            let value = term.forward(batch);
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
