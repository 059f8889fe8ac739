//! The closed-loop evaluation of `forefly-agent` with a run's [`Observer`]
//! showing its progress: one task per policy, one unit per episode.

use burn::tensor::Device;
use forefly_agent::{Baseline, Inputs, Reflex};
use forefly_metrics::Episode;
use forefly_model::{ForeFly, InstructionTokenizer};
use forefly_sim::EpisodeSpec;

use crate::error::{Result, TrainError};
use crate::observer::Observer;

/// [`forefly_agent::evaluate_model`]: flies `model` (on the plain `device`)
/// on every episode of `specs` (an [`forefly_agent::EvalSet`]'s, or held-out
/// training episodes to tune on), its actions guarded by `reflex`; the
/// observer's task is `task`, one unit per episode.
pub fn evaluate_model(
    model: &ForeFly,
    tokenizer: &InstructionTokenizer,
    specs: &[EpisodeSpec],
    reflex: Reflex,
    device: &Device,
    observer: &dyn Observer,
    task: &str,
) -> Result<Vec<Episode>> {
    evaluate_model_with(
        model,
        tokenizer,
        specs,
        Inputs::TRUE,
        reflex,
        device,
        observer,
        task,
    )
}

/// [`evaluate_model`] with `inputs` in place of the true instruction and
/// views ([`forefly_agent::evaluate_model_with`], an input ablation).
// The agent's seven arguments, and the observer's task.
#[allow(clippy::too_many_arguments)]
pub fn evaluate_model_with(
    model: &ForeFly,
    tokenizer: &InstructionTokenizer,
    specs: &[EpisodeSpec],
    inputs: Inputs,
    reflex: Reflex,
    device: &Device,
    observer: &dyn Observer,
    task: &str,
) -> Result<Vec<Episode>> {
    observer.task(task, specs.len(), 0);
    let episodes = forefly_agent::evaluate_model_with(
        model,
        tokenizer,
        specs,
        inputs,
        reflex,
        device,
        |_| {
            observer.advance(None);
        },
    )?;
    observer.task_done();
    Ok(episodes)
}

/// [`forefly_agent::evaluate_baseline`]: the episodes of a baseline on
/// `specs` (`seed` drives the random one); the observer's task is the
/// baseline's name.
pub fn evaluate_baseline(
    baseline: Baseline,
    specs: &[EpisodeSpec],
    seed: u64,
    observer: &dyn Observer,
) -> Result<Vec<Episode>> {
    observer.task(baseline.as_str(), specs.len(), 0);
    let episodes = forefly_agent::evaluate_baseline(baseline, specs, seed, |_| {
        observer.advance(None);
    })?;
    observer.task_done();
    Ok(episodes)
}

/// A flight's episodes and seconds.
type Flown = (Vec<Episode>, f64);

/// Evaluation flights the run flies two at a time ([`fly_together`]).
pub(crate) const CONCURRENT_FLIGHTS: usize = 2;

/// What one flight of a run's evaluation flies.
#[derive(Clone, Copy)]
pub(crate) enum Pilot<'a> {
    /// A network with these inputs, guarded by the run's reflex.
    Model(&'a ForeFly, Inputs),
    /// A baseline policy (the run's seed drives the random one).
    Baseline(Baseline),
}

/// One flight of a run's evaluation: who flies which episodes, and the
/// policy's name in the reports.
#[derive(Clone, Copy)]
pub(crate) struct Flight<'a> {
    /// The policy's name (`forefly-shuffled`, `bearing`).
    pub name: &'a str,
    /// Who flies.
    pub pilot: Pilot<'a>,
    /// The episodes.
    pub specs: &'a [EpisodeSpec],
}

impl<'a> Flight<'a> {
    /// `pilot` on `specs`, reported as `name`.
    pub(crate) fn new(name: &'a str, pilot: Pilot<'a>, specs: &'a [EpisodeSpec]) -> Self {
        Self { name, pilot, specs }
    }

    /// Its parts ([`forefly_agent::flight_parts`] for a network, which
    /// flies a split at a time; a baseline's flight is one part).
    fn parts(&self) -> Vec<std::borrow::Cow<'a, [EpisodeSpec]>> {
        match self.pilot {
            Pilot::Model(_, inputs) => forefly_agent::flight_parts(self.specs, inputs)
                .into_iter()
                .map(std::borrow::Cow::Owned)
                .collect(),
            Pilot::Baseline(_) => vec![std::borrow::Cow::Borrowed(self.specs)],
        }
    }

    /// The rank of its parts in the order they start, longest first: the
    /// shuffled instructions time out most, views are rendered for the
    /// networks and for `bearing-avoid`, blank views and the other
    /// baselines are quick.
    fn kind(&self) -> u8 {
        match self.pilot {
            Pilot::Model(_, i) if i == Inputs::SHUFFLED => 0,
            Pilot::Model(_, i) if i.views == forefly_agent::Views::Blank => 2,
            Pilot::Model(..) | Pilot::Baseline(Baseline::BearingAvoid) => 1,
            Pilot::Baseline(_) => 3,
        }
    }
}

/// One part of one flight, as [`fly_together`] schedules it.
struct Part<'a> {
    /// Its flight's index in the list.
    flight: usize,
    /// Its index among its flight's parts.
    index: usize,
    /// The part's episodes.
    specs: std::borrow::Cow<'a, [EpisodeSpec]>,
}

/// Flies every flight's parts (a network's split by split, a baseline's
/// whole), [`CONCURRENT_FLIGHTS`] at a time (the longest kind first, the
/// next one starting where one ends), and returns each flight's episodes
/// (its parts' in order) and seconds (its parts' summed) in list order, or
/// the first error in list order once all have ended. Each flight's
/// episodes are those it flies alone ([`forefly_agent::evaluate_model_with`]
/// flies the same parts), bit for bit: a part keeps its own lockstep
/// batches and their two-part split, whatever flies beside it (one keeps
/// about 1.4 of the two cores busy; two keep both). The observer's task is
/// `task`, one unit per episode of all flights.
// The run's networks and baselines, the agent's settings, the observer's task.
#[allow(clippy::too_many_arguments)]
pub(crate) fn fly_together(
    flights: &[Flight<'_>],
    tokenizer: &InstructionTokenizer,
    reflex: Reflex,
    device: &Device,
    seed: u64,
    observer: &dyn Observer,
    task: &str,
) -> Result<Vec<Flown>> {
    let total = flights.iter().map(|f| f.specs.len()).sum();
    observer.task(task, total, 0);
    let mut parts: Vec<Part<'_>> = flights
        .iter()
        .enumerate()
        .flat_map(|(flight, f)| {
            f.parts()
                .into_iter()
                .enumerate()
                .map(move |(index, specs)| Part {
                    flight,
                    index,
                    specs,
                })
        })
        .collect();
    parts.sort_by_key(|p| (flights[p.flight].kind(), std::cmp::Reverse(p.specs.len())));
    let next = std::sync::atomic::AtomicUsize::new(0);
    let fly_one = |part: &Part<'_>| -> Result<Flown> {
        let clock = std::time::Instant::now();
        let advance = |_: &Episode| observer.advance(None);
        let episodes = match flights[part.flight].pilot {
            Pilot::Model(model, inputs) => forefly_agent::evaluate_part(
                model,
                tokenizer,
                &part.specs,
                inputs.views,
                reflex,
                device,
                advance,
            )?,
            Pilot::Baseline(baseline) => {
                forefly_agent::evaluate_baseline(baseline, &part.specs, seed, advance)?
            }
        };
        Ok((episodes, clock.elapsed().as_secs_f64()))
    };
    let worker = || -> Vec<(usize, Result<Flown>)> {
        let mut done = Vec::new();
        loop {
            let n = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            let Some(part) = parts.get(n) else {
                return done;
            };
            done.push((n, fly_one(part)));
        }
    };
    let mut slots: Vec<Option<Result<Flown>>> = (0..parts.len()).map(|_| None).collect();
    std::thread::scope(|scope| -> Result<()> {
        let handles: Vec<_> = (0..CONCURRENT_FLIGHTS.min(parts.len()))
            .map(|_| scope.spawn(worker))
            .collect();
        let mut panicked = false;
        for h in handles {
            match h.join() {
                Ok(done) => done.into_iter().for_each(|(n, r)| slots[n] = Some(r)),
                Err(_) => panicked = true,
            }
        }
        if panicked {
            return Err(TrainError::WorkerPanicked {
                what: "an evaluation flight",
            });
        }
        Ok(())
    })?;
    observer.task_done();
    // Back to list order, each flight's parts in order.
    let mut order: Vec<usize> = (0..parts.len()).collect();
    order.sort_by_key(|&n| (parts[n].flight, parts[n].index));
    let mut flown: Vec<Result<Flown>> = flights.iter().map(|_| Ok((Vec::new(), 0.0))).collect();
    for n in order {
        let part = slots[n].take().unwrap_or(Err(TrainError::WorkerPanicked {
            what: "an evaluation flight",
        }));
        let into = &mut flown[parts[n].flight];
        match (into.as_mut(), part) {
            (Ok((episodes, secs)), Ok((more, s))) => {
                episodes.extend(more);
                *secs += s;
            }
            (Ok(_), Err(e)) => *into = Err(e),
            (Err(_), _) => {}
        }
    }
    flown.into_iter().collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::observer::Silent;
    use forefly_agent::EvalSet;
    use forefly_model::{DeviceChoice, ForeFlyConfig};

    /// Two at a time, in an order of their own, every flight gives the
    /// episodes it gives flown alone, bit for bit, in list order.
    #[test]
    fn flights_flown_together_are_the_flights_flown_alone() {
        let device = crate::Devices::new(DeviceChoice::Flex).expect("flex").plain;
        let model = ForeFlyConfig::tiny().init(&device).expect("tiny");
        let tokenizer = InstructionTokenizer::builtin().expect("tokenizer");
        let specs = EvalSet::all(2).specs().expect("specs");
        let flights = [
            Flight::new("fixed", Pilot::Baseline(Baseline::Fixed), &specs),
            Flight::new("true", Pilot::Model(&model, Inputs::TRUE), &specs),
            Flight::new("blank", Pilot::Model(&model, Inputs::BLANK), &specs[..3]),
            Flight::new("shuffled", Pilot::Model(&model, Inputs::SHUFFLED), &specs),
        ];
        let flown = fly_together(
            &flights,
            &tokenizer,
            Reflex::Depth,
            &device,
            0,
            &Silent,
            "test",
        )
        .expect("flown");
        assert_eq!(flown.len(), flights.len());
        for (flight, (episodes, secs)) in flights.iter().zip(&flown) {
            let alone = match flight.pilot {
                Pilot::Model(m, inputs) => forefly_agent::evaluate_model_with(
                    m,
                    &tokenizer,
                    flight.specs,
                    inputs,
                    Reflex::Depth,
                    &device,
                    |_| {},
                ),
                Pilot::Baseline(b) => forefly_agent::evaluate_baseline(b, flight.specs, 0, |_| {}),
            }
            .expect("alone");
            assert_eq!(episodes, &alone, "{}", flight.name);
            assert!(secs.is_finite() && *secs > 0.0);
        }
    }
}
