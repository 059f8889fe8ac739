//! One training stage (Sec. 3.4, eq. `training_objective`): mini-batches of
//! samples, `L = L_W + L_A` (or any [`Objective`]), backward, gradient-norm
//! clipping and AdamW with the [`Schedule`]'s rate. Batches are a pure
//! function of `(seed, step)`, so a run resumed at step `k` sees the batches
//! the uninterrupted run saw. A NaN or infinite loss stops the stage with an
//! error before the step is applied.

use burn::optim::grad_clipping::GradientClippingConfig;
use burn::optim::{AdamWConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::Device;
use forefly_agent::{BatchShape, EpisodeView, make_batch};
use forefly_data::Sample;
use forefly_losses::{BatchCounts, Objective, TermValue};
use forefly_model::ForeFly;
use forefly_sim::Rng;

use crate::error::{Result, TrainError};
use crate::fit::parallel::parallel_grads;
use crate::fit::schedule::Schedule;

/// Every sample of a set of demonstrations.
#[derive(Debug, Clone)]
pub struct TrainSet<'a> {
    episodes: Vec<EpisodeView<'a>>,
    samples: Vec<Vec<Sample>>,
    index: Vec<(usize, usize)>,
}

impl<'a> TrainSet<'a> {
    /// The samples of `episodes` (`samples[i]` those of `episodes[i]`).
    pub fn new(episodes: Vec<EpisodeView<'a>>, samples: Vec<Vec<Sample>>) -> Self {
        let index = samples
            .iter()
            .enumerate()
            .flat_map(|(e, s)| (0..s.len()).map(move |k| (e, k)))
            .collect();
        Self {
            episodes,
            samples,
            index,
        }
    }

    /// Every sample of `demos`.
    pub fn from_demos(demos: impl IntoIterator<Item = &'a crate::data::demo::Demo>) -> Self {
        let (episodes, samples) = demos
            .into_iter()
            .map(|d| (d.view(), d.samples.clone()))
            .unzip();
        Self::new(episodes, samples)
    }

    /// The same set with every stop sample (a label of zero magnitude, the
    /// end of a demonstration) drawn `times` times per epoch instead of once.
    /// A demonstration has one stop among about 50 states, and under the L1
    /// magnitude term of `L_A` a stop that looks like the glide steps before
    /// it is outvoted by them (the median wins): in one seed of the default
    /// run the model never learned to stop. Repeating the rare state is the
    /// usual remedy; `times <= 1` leaves the set as it is.
    pub fn with_stops_repeated(mut self, times: usize) -> Self {
        let stops: Vec<(usize, usize)> = self
            .index
            .iter()
            .copied()
            .filter(|&(e, k)| self.samples[e][k].action.magnitude_m == 0.0)
            .collect();
        for _ in 1..times {
            self.index.extend_from_slice(&stops);
        }
        self
    }

    /// The same set with every turn state (a label that turns more than
    /// [`crate::TURN_DEG`] from the previous state's: the first heading,
    /// corners, the start of the glide) drawn `times` times per epoch. About
    /// one state in 13 turns, and "carry on" is right at all the others, so
    /// the turns are what a policy learns last and misses in closed loop;
    /// `times <= 1` leaves the set as it is.
    pub fn with_turns_repeated(self, times: usize) -> Self {
        self.repeat_where(times, crate::data::rare::turn_states)
    }

    /// The same set with every detour state (a label more than
    /// [`crate::DETOUR_DEG`] off the horizontal bearing to the target,
    /// further than [`crate::DETOUR_FROM_M`] from it: the states where the
    /// expert's route leaves the bearing, around a building or along a
    /// street) drawn `times` times per epoch. With the guidance token's
    /// bearing as an input, "fly the bearing" is right at most states and
    /// wrong at these, where the learned policy's collisions happen;
    /// `times <= 1` leaves the set as it is.
    pub fn with_detours_repeated(self, times: usize) -> Self {
        self.repeat_where(times, crate::data::rare::detour_states)
    }

    /// The same set with every near state (a surface under
    /// [`crate::NEAR_M`] beside the UAV at its cruise, measured by its
    /// depth views' clearance, at least `from_m` metres from the target
    /// horizontally) drawn `times` times per epoch: the few states where the
    /// expert's label keeps the UAV off a wall; `times <= 1` leaves the set
    /// as it is.
    pub fn with_near_repeated(self, times: usize, from_m: f64) -> Self {
        self.repeat_where(times, |view, samples| {
            crate::data::rare::near_states(view, samples, from_m)
        })
    }

    /// The same set with every glide state (a label pointing down more
    /// steeply than [`crate::GLIDE_DOWN`]: the expert's descent onto the
    /// target, about seven states a demonstration) drawn `times` times per
    /// epoch; `times <= 1` leaves the set as it is.
    pub fn with_glides_repeated(self, times: usize) -> Self {
        self.repeat_where(times, crate::data::rare::glide_states)
    }

    /// Appends `times - 1` more draws of every state `pick` marks (one flag
    /// per sample of an episode), in episode and sample order.
    fn repeat_where(
        mut self,
        times: usize,
        pick: impl Fn(&EpisodeView<'_>, &[Sample]) -> Vec<bool>,
    ) -> Self {
        if times <= 1 {
            return self;
        }
        let mut picked = Vec::new();
        for (e, (view, samples)) in self.episodes.iter().zip(&self.samples).enumerate() {
            let flags = pick(view, samples);
            picked.extend(
                flags
                    .into_iter()
                    .enumerate()
                    .filter(|&(_, f)| f)
                    .map(|(k, _)| (e, k)),
            );
        }
        for _ in 1..times {
            self.index.extend_from_slice(&picked);
        }
        self
    }

    /// Number of samples (repeated ones counted each time).
    pub fn len(&self) -> usize {
        self.index.len()
    }

    /// Whether there is no sample.
    pub fn is_empty(&self) -> bool {
        self.index.is_empty()
    }

    /// The `(episode, sample)` pairs of step `step`: the epoch's shuffled
    /// order (a permutation drawn from `(seed, epoch)`), `batch` at a time.
    pub fn batch_indices(&self, seed: u64, step: usize, batch: usize) -> Vec<(usize, usize)> {
        let n = self.index.len();
        let mut out = Vec::with_capacity(batch);
        let mut cached: Option<(usize, Vec<usize>)> = None;
        for j in 0..batch {
            let global = step * batch + j;
            let epoch = global / n;
            if cached.as_ref().is_none_or(|c| c.0 != epoch) {
                cached = Some((epoch, permutation(n, seed, epoch as u64)));
            }
            if let Some((_, perm)) = &cached {
                out.push(self.index[perm[global % n]]);
            }
        }
        out
    }
}

/// A Fisher-Yates permutation of `0..n` from `(seed, epoch)`.
fn permutation(n: usize, seed: u64, epoch: u64) -> Vec<usize> {
    let mut rng = Rng::derive(seed, 0x5eed_0000 ^ epoch);
    let mut p: Vec<usize> = (0..n).collect();
    for i in (1..n).rev() {
        p.swap(i, rng.below(i + 1));
    }
    p
}

/// What one step reports.
#[derive(Debug, Clone, PartialEq)]
pub struct StepLog {
    /// Step index within the stage (0-based).
    pub step: usize,
    /// Learning rate used.
    pub lr: f64,
    /// Total loss.
    pub loss: f64,
    /// Each term of the objective, by name.
    pub terms: Vec<(String, f64)>,
}

/// Parameters of a stage.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StageConfig {
    /// Learning-rate schedule (its `total` is the stage's step count).
    pub schedule: Schedule,
    /// Samples per step.
    pub batch: usize,
    /// Global gradient-norm clip.
    pub grad_clip: f32,
    /// AdamW weight decay.
    pub weight_decay: f32,
    /// Seed of the batch order.
    pub seed: u64,
    /// Data-parallel replicas: each batch is split into this many
    /// contiguous parts, each part run (forward, loss, backward) on its own
    /// thread by a replica of the model ([`crate::parallel_grads`]: part `k`
    /// on the `k`-th of [`run_stage`]'s devices, cycling), and the gradients summed
    /// before one optimizer step. The parts' losses are weighted so their
    /// sum is the whole batch's ([`Objective::forward_part`]): the same
    /// step as one replica up to float rounding. 1: one thread, exactly
    /// the single-replica arithmetic.
    pub replicas: usize,
}

impl StageConfig {
    /// The AdamW optimizer of this stage (with clipping).
    pub fn optimizer(&self) -> ModuleOptimizer {
        AdamWConfig::new()
            .with_weight_decay(self.weight_decay)
            .with_grad_clipping(Some(GradientClippingConfig::Norm(self.grad_clip)))
            .init()
    }
}

/// What a stage trains on and how: the set, the objective, the optimizer's
/// settings and the batch contract of the network.
#[derive(Clone, Copy)]
pub struct Stage<'a> {
    /// The samples.
    pub set: &'a TrainSet<'a>,
    /// `L = L_W + L_A` or another weighting.
    pub objective: &'a Objective,
    /// Schedule, batch size, clipping, weight decay, seed.
    pub config: StageConfig,
    /// [`BatchShape::for_model`] of the network trained.
    pub shape: BatchShape,
}

/// Runs `steps` of a stage (all of it is `0..stage.config.schedule.total`; a resumed
/// run starts later) on `model`, which lives on the main device, usually the
/// first of the autodiff `devices` (they are where the replicas run,
/// [`StageConfig::replicas`]; a worker's device is one more), calling
/// `after` with the model, the optimizer and the log of every step (logging,
/// checkpoints; an error from it stops the stage).
pub fn run_stage(
    mut model: ForeFly,
    stage: &Stage<'_>,
    optim: &mut ModuleOptimizer,
    steps: std::ops::Range<usize>,
    devices: &[Device],
    mut after: impl FnMut(&ForeFly, &ModuleOptimizer, &StepLog) -> Result<()>,
) -> Result<ForeFly> {
    let Stage {
        set,
        objective,
        config: ref cfg,
        shape,
    } = *stage;
    if set.is_empty() {
        return Err(TrainError::EmptyTrainSet);
    }
    for (i, e) in set.episodes.iter().enumerate() {
        shape.check(e, &format!("training episode {i}"))?;
    }
    let Some(device) = devices.first() else {
        return Err(TrainError::InvalidRun {
            field: "devices",
            value: String::new(),
            reason: "at least one device",
        });
    };
    for step in steps {
        let picks = set.batch_indices(cfg.seed, step, cfg.batch.max(1));
        let items: Vec<_> = picks
            .iter()
            .map(|&(e, k)| (set.episodes[e], &set.samples[e][k]))
            .collect();
        let (value, terms, grads) = if cfg.replicas <= 1 || items.len() < 2 {
            let b = make_batch(&items, &model.trajectory, shape, device);
            let (loss, terms) = objective.forward(&b.forward(&model));
            let (value, terms) = read_loss(&loss, terms);
            (
                value,
                terms,
                GradientsParams::from_grads(loss.backward(), &model),
            )
        } else {
            replicated_step(&model, &items, objective, shape, cfg.replicas, devices)?
        };
        if !value.is_finite() {
            return Err(TrainError::NonFiniteLoss { step, terms });
        }
        let lr = cfg.schedule.lr(step);
        model = optim.step(lr, model, grads);
        after(
            &model,
            optim,
            &StepLog {
                step,
                lr,
                loss: value,
                terms,
            },
        )?;
    }
    Ok(model)
}

/// A step's loss, its terms by name, and the gradients.
type StepResult = (f64, Vec<(String, f64)>, GradientsParams);

/// The counts of `items` the loss terms average over.
fn counts(items: &[(EpisodeView<'_>, &Sample)]) -> BatchCounts {
    BatchCounts {
        samples: items.len(),
        with_targets: items.iter().filter(|(_, s)| !s.is_terminal()).count(),
    }
}

/// The loss and its terms on the host.
fn read_loss(loss: &burn::tensor::Tensor<1>, terms: Vec<TermValue>) -> (f64, Vec<(String, f64)>) {
    let value: f64 = loss.clone().into_scalar::<f32>().into();
    let terms = terms
        .into_iter()
        .map(|t| (t.name.to_string(), f64::from(t.value.into_scalar::<f32>())))
        .collect();
    (value, terms)
}

/// One step's loss, terms and gradients with the batch `items` split into
/// `replicas` contiguous parts ([`StageConfig::replicas`]), part `k` run by a
/// replica on `devices[k % devices.len()]` ([`parallel_grads`]).
fn replicated_step(
    model: &ForeFly,
    items: &[(EpisodeView<'_>, &Sample)],
    objective: &Objective,
    shape: BatchShape,
    replicas: usize,
    devices: &[Device],
) -> Result<StepResult> {
    let whole = counts(items);
    let per = items.len().div_ceil(replicas.min(items.len()));
    let chunks: Vec<_> = items.chunks(per).collect();
    let step = parallel_grads(model, devices, chunks.len(), |k, replica, device| {
        let part = chunks[k];
        let b = make_batch(part, &replica.trajectory, shape, device);
        let (loss, terms) = objective.forward_part(&b.forward(replica), counts(part), whole);
        let read = read_loss(&loss, terms);
        (read, GradientsParams::from_grads(loss.backward(), replica))
    })?;
    let mut value = 0.0;
    let mut terms: Vec<(String, f64)> = Vec::new();
    for (v, t) in step.parts {
        value += v;
        for (k, (name, x)) in t.into_iter().enumerate() {
            match terms.get_mut(k) {
                Some(slot) => slot.1 += x,
                None => terms.push((name, x)),
            }
        }
    }
    Ok((value, terms, step.grads))
}
