//! An exponential moving average of a model's trainable weights (Polyak
//! averaging), kept beside a phase's training: the network a run can fly is
//! the average of its last few hundred steps instead of the last step's
//! weights, which a batch of 16 has pushed in its own direction.
//!
//! Not in the paper: a training-side choice ([`crate::RunConfig::ema_decay`]),
//! measured in docs/history/09-weight-average.md.

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::tensor::Tensor;
use forefly_model::ForeFly;

use crate::error::{Result, TrainError};

/// The average of a phase's weights: `a <- r a + (1 - r) w` after every
/// optimizer step, with `r = min(decay, (1 + n) / (10 + n))` at the `n`-th
/// update (the warm-up keeps the first steps' weights from lingering), over
/// every parameter the step trains; frozen ones (the pretrained encoder)
/// stay as they are. The average lives off the autodiff graph.
#[derive(Clone, Debug)]
pub struct WeightAverage {
    model: ForeFly,
    /// Each float parameter's shape, in visiting order: what a trained
    /// model must match.
    shapes: Vec<Vec<usize>>,
    decay: f64,
    updates: usize,
}

impl WeightAverage {
    /// Starts the average at `model`'s weights.
    pub fn new(model: &ForeFly, decay: f64) -> Self {
        Self::resume(model.clone(), decay, 0)
    }

    /// Continues an average `model` that has seen `updates` updates (a
    /// checkpoint's, with the phase's step as the count).
    pub fn resume(model: ForeFly, decay: f64, updates: usize) -> Self {
        let model = model.valid();
        let mut own = Weights::default();
        model.visit(&mut own);
        Self {
            model,
            shapes: own.shapes,
            decay,
            updates,
        }
    }

    /// The weight the average keeps at its next update.
    fn rate(&self) -> f64 {
        let n = self.updates as f64;
        self.decay.min((1.0 + n) / (10.0 + n))
    }

    /// Folds `trained`'s current weights into the average. `trained` must
    /// have the averaged model's structure (the same phase's network).
    pub fn update(&mut self, trained: &ForeFly) -> Result<()> {
        let mut seen = Weights::default();
        trained.visit(&mut seen);
        if self.shapes != seen.shapes {
            return Err(TrainError::AverageStructure {
                average: self.shapes.len(),
                trained: seen.shapes.len(),
            });
        }
        let mut blend = Blend {
            weights: seen.values.into_iter(),
            keep: self.rate(),
        };
        self.model = self.model.clone().map(&mut blend);
        self.updates += 1;
        Ok(())
    }

    /// The averaged network (off the graph).
    pub fn model(&self) -> &ForeFly {
        &self.model
    }

    /// The averaged network, taken.
    pub fn into_model(self) -> ForeFly {
        self.model
    }

    /// Updates so far.
    pub fn updates(&self) -> usize {
        self.updates
    }
}

/// Each float parameter's shape and value off the graph, flattened, in
/// visiting order; `None` for one that is not trained.
#[derive(Default)]
struct Weights {
    shapes: Vec<Vec<usize>>,
    values: Vec<Option<Tensor<1>>>,
}

impl ModuleVisitor for Weights {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let value: &Tensor<D> = param;
        let dims = value.dims();
        let n: usize = dims.iter().product();
        self.shapes.push(dims.to_vec());
        self.values.push(
            value
                .is_require_grad()
                .then(|| value.clone().inner().reshape([n])),
        );
    }
}

/// `a <- keep a + (1 - keep) w` for each parameter of the average, `w`
/// taken in the same visiting order.
struct Blend<I> {
    weights: I,
    keep: f64,
}

impl<I: Iterator<Item = Option<Tensor<1>>>> ModuleMapper for Blend<I> {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        match self.weights.next().flatten() {
            Some(w) => {
                let keep = self.keep;
                param.map(|a| {
                    let dims = a.dims();
                    a.mul_scalar(keep) + w.reshape(dims).mul_scalar(1.0 - keep)
                })
            }
            None => param,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use forefly_model::{DeviceChoice, ForeFlyConfig};

    /// Every float parameter's values, trained or not, in visiting order.
    fn values<M: Module>(m: &M) -> Vec<Vec<f32>> {
        struct All(Vec<Vec<f32>>);
        impl ModuleVisitor for All {
            fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
                let t: &Tensor<D> = param;
                let data = t.clone().into_data().convert::<f32>();
                self.0.push(data.try_to_vec().expect("f32"));
            }
        }
        let mut all = All(Vec::new());
        m.visit(&mut all);
        all.0
    }

    #[test]
    fn the_average_follows_its_recurrence_and_keeps_frozen_weights() {
        let device = DeviceChoice::Flex.device().expect("flex").autodiff();
        let cfg = ForeFlyConfig::tiny();
        device.seed(1);
        let mut start = cfg.init(&device).expect("init");
        start.visual = start.visual.frozen();
        device.seed(2);
        let mut other = cfg.init(&device).expect("init");
        other.visual = other.visual.frozen();
        let mut avg = WeightAverage::new(&start, 0.9);
        avg.update(&other).expect("same structure");
        avg.update(&other).expect("same structure");
        assert_eq!(avg.updates(), 2);
        // The frozen encoder is the start's, exactly.
        assert_eq!(values(&avg.model().visual), values(&start.visual));
        assert_ne!(values(&other.visual), values(&start.visual));
        // Every trained value: r1 = min(0.9, 1/10), then r2 = min(0.9, 2/11).
        let (r1, r2) = (0.1f64, 2.0f64 / 11.0);
        let (a, s, o) = (values(avg.model()), values(&start), values(&other));
        let (vs, vo) = (values(&start.visual), values(&other.visual));
        let frozen = vs.iter().zip(&vo).filter(|(a, b)| a != b).count();
        let (mut kept, mut averaged) = (0, 0);
        for ((pa, ps), po) in a.iter().zip(&s).zip(&o) {
            if pa == ps && ps != po {
                kept += 1;
                continue;
            }
            for ((&x, &y), &z) in pa.iter().zip(ps).zip(po) {
                let once = r1 * f64::from(y) + (1.0 - r1) * f64::from(z);
                let want = r2 * once + (1.0 - r2) * f64::from(z);
                assert!((f64::from(x) - want).abs() <= 1e-5, "{x} vs {want}");
            }
            averaged += 1;
        }
        // Constant initialisations (norm weights, biases) equal in both
        // networks fall under the recurrence above.
        assert_eq!(kept, frozen);
        assert!(averaged > 10, "{averaged} averaged parameters");
    }

    #[test]
    fn another_structure_is_refused() {
        let device = DeviceChoice::Flex.device().expect("flex").autodiff();
        let tiny = ForeFlyConfig::tiny().init(&device).expect("init");
        let fewer = ForeFlyConfig::tiny()
            .with_proximal(false)
            .with_route_critical(false)
            .with_priming(false)
            .init(&device)
            .expect("init");
        let mut avg = WeightAverage::new(&tiny, 0.99);
        match avg.update(&fewer) {
            Err(TrainError::AverageStructure { average, trained }) => {
                assert_ne!(average, trained)
            }
            other => panic!("expected AverageStructure, got {other:?}"),
        }
    }
}
