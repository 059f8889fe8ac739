//! Closed-loop evaluation in the built-in world (TravelUAV's protocol, Sec.
//! 4.1): which episodes, the model's and the baselines' flights on them, and
//! the episode files a report is computed from.

use std::path::Path;
use std::sync::mpsc;

use burn::tensor::Device;
use forefly_metrics::{
    Episode, Evaluation, Protocol, Report, Split, outcome_metrics, write_episodes,
};
use forefly_model::{ForeFly, InstructionTokenizer};
use forefly_sim::{EnvConfig, EpisodeSpec, PlannerConfig, Purpose, SimEnv, WorldCache};

use crate::baseline::Baseline;
use crate::error::{AgentError, Result, io};
use crate::flight::{FlightConfig, fly};
use crate::inputs::{Inputs, Views};
use crate::reflex::Reflex;

/// The evaluation episodes: the first `per_split` of each split's held-out
/// stream (never a training demonstration: see `forefly_sim::episode_slot`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EvalSet {
    /// The splits, in order.
    pub splits: Vec<Split>,
    /// Episodes per split.
    pub per_split: usize,
}

impl EvalSet {
    /// `per_split` episodes of seen, unseen_map and unseen_object.
    pub fn all(per_split: usize) -> Self {
        Self {
            splits: Split::ALL.to_vec(),
            per_split,
        }
    }

    /// Every episode, split by split.
    pub fn specs(&self) -> Result<Vec<EpisodeSpec>> {
        let mut worlds = WorldCache::new(PlannerConfig::default());
        let mut out = Vec::with_capacity(self.splits.len() * self.per_split);
        for &s in &self.splits {
            out.extend(worlds.episodes(s, Purpose::Eval, self.per_split)?);
        }
        Ok(out)
    }

    /// How many episodes it holds.
    pub fn len(&self) -> usize {
        self.splits.len() * self.per_split
    }

    /// Whether it holds none.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Flies `model` (on the plain `device`) on every episode of `specs` (an
/// [`EvalSet`]'s, or held-out training episodes to tune on) and returns
/// their records in the order of `specs`; `on_done` is called after each
/// finished episode (in the order they finish), to show progress.
pub fn evaluate_model(
    model: &ForeFly,
    tokenizer: &InstructionTokenizer,
    specs: &[EpisodeSpec],
    device: &Device,
    on_done: impl FnMut(&Episode),
) -> Result<Vec<Episode>> {
    evaluate_model_with(
        model,
        tokenizer,
        specs,
        Inputs::TRUE,
        Reflex::None,
        device,
        on_done,
    )
}

/// [`evaluate_model`] with `inputs` in place of the true instruction and
/// views (an input ablation, [`Inputs`]) and the actions guarded by
/// `reflex`; the records keep each episode's target and route, and the
/// instruction it was flown with. The episodes fly in [`flight_parts`], one
/// after the other.
pub fn evaluate_model_with(
    model: &ForeFly,
    tokenizer: &InstructionTokenizer,
    specs: &[EpisodeSpec],
    inputs: Inputs,
    reflex: Reflex,
    device: &Device,
    mut on_done: impl FnMut(&Episode),
) -> Result<Vec<Episode>> {
    let mut episodes = Vec::with_capacity(specs.len());
    for part in flight_parts(specs, inputs) {
        episodes.extend(evaluate_part(
            model,
            tokenizer,
            &part,
            inputs.views,
            reflex,
            device,
            &mut on_done,
        )?);
    }
    Ok(episodes)
}

/// The parts a model's flight of `specs` with `inputs` flies in, in order:
/// the episodes as flown (the instructions paired over the whole list,
/// [`Inputs::specs`]) cut where the split changes. Each part is a lockstep
/// flight of its own ([`fly`]: 32 episodes at a time, a slot refilled as
/// one ends), so the parts of one flight can fly side by side, and a
/// split's episodes do not depend on the other splits of the list.
pub fn flight_parts(specs: &[EpisodeSpec], inputs: Inputs) -> Vec<Vec<EpisodeSpec>> {
    let mut parts: Vec<Vec<EpisodeSpec>> = Vec::new();
    for spec in inputs.specs(specs) {
        match parts.last_mut() {
            Some(part) if part[0].split == spec.split => part.push(spec),
            _ => parts.push(vec![spec]),
        }
    }
    parts
}

/// One of [`flight_parts`] flown: `model` on `part` (the instructions as
/// given) with `views`, guarded by `reflex`; `on_done` as in
/// [`evaluate_model`].
pub fn evaluate_part(
    model: &ForeFly,
    tokenizer: &InstructionTokenizer,
    part: &[EpisodeSpec],
    views: Views,
    reflex: Reflex,
    device: &Device,
    mut on_done: impl FnMut(&Episode),
) -> Result<Vec<Episode>> {
    let config = FlightConfig {
        views,
        reflex,
        ..FlightConfig::for_model(model)?
    };
    let rollouts = fly(model, tokenizer, part, &config, device, |r| {
        on_done(&r.episode)
    })?;
    Ok(rollouts.into_iter().map(|r| r.episode).collect())
}

/// The episodes of a baseline on `specs` (`seed` drives the random one);
/// `on_done` is called after each episode. The deterministic baselines fly
/// contiguous parts of `specs` on up to [`BASELINE_THREADS`] threads (the
/// same episodes as one thread: each episode starts afresh); the random one
/// flies them in order on one, its draws running on across episodes.
pub fn evaluate_baseline(
    baseline: Baseline,
    specs: &[EpisodeSpec],
    seed: u64,
    mut on_done: impl FnMut(&Episode),
) -> Result<Vec<Episode>> {
    let mut config = EnvConfig::default();
    config.render = baseline.policy(seed, &config).needs_views();
    let cores = std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get);
    let threads = match baseline {
        Baseline::Random => 1,
        _ => cores.clamp(1, BASELINE_THREADS),
    };
    let per = specs.len().div_ceil(threads).max(1);
    let fly_part =
        |first: usize, part: &[EpisodeSpec], tx: &mpsc::Sender<Result<(usize, Episode)>>| {
            let run = || -> Result<()> {
                let mut policy = baseline.policy(seed, &config);
                let mut env = SimEnv::new(config)?;
                for (k, spec) in part.iter().enumerate() {
                    let episode = forefly_sim::rollout(&mut env, policy.as_mut(), spec).map_err(
                        |source| AgentError::Episode {
                            episode: spec.id.clone(),
                            source,
                        },
                    )?;
                    if tx.send(Ok((first + k, episode))).is_err() {
                        break;
                    }
                }
                Ok(())
            };
            if let Err(e) = run() {
                // The receiver outlives every part; a send fails only once it
                // has stopped listening after an error.
                let _ = tx.send(Err(e));
            }
        };
    let mut out: Vec<Option<Episode>> = vec![None; specs.len()];
    let mut failed = None;
    std::thread::scope(|scope| {
        let (tx, rx) = mpsc::channel();
        for (p, part) in specs.chunks(per).enumerate() {
            let tx = tx.clone();
            let fly_part = &fly_part;
            scope.spawn(move || fly_part(p * per, part, &tx));
        }
        drop(tx);
        for message in rx {
            match message {
                Ok((i, episode)) => {
                    on_done(&episode);
                    out[i] = Some(episode);
                }
                Err(e) => {
                    failed.get_or_insert(e);
                }
            }
        }
    });
    if let Some(e) = failed {
        return Err(e);
    }
    Ok(out.into_iter().flatten().collect())
}

/// Threads the deterministic baselines fly on at most.
pub const BASELINE_THREADS: usize = 2;

/// The report of `episodes` under `protocol`.
pub fn report(episodes: &[Episode], protocol: Protocol) -> Result<Report> {
    let mut eval = Evaluation::new(protocol)?;
    for e in episodes {
        eval.add(e)?;
    }
    Ok(eval.report())
}

/// A policy's results: the metrics of the paper's tables and how its
/// episodes ended (success, stopped far, collided, timed out; percent).
#[derive(Debug, Clone)]
pub struct PolicyReport {
    /// NE, SR, OSR, SPL per group and subset.
    pub metrics: Report,
    /// [`forefly_metrics::outcome_metrics`] per group and subset.
    pub outcomes: Report,
}

/// Writes `out/episodes/<policy>-<split>.jsonl` (one file per split, the
/// `bench-metrics` format) and returns the policy's reports under the
/// default protocol.
pub fn write_policy_episodes(
    out: &Path,
    policy: &str,
    episodes: &[Episode],
) -> Result<PolicyReport> {
    let dir = out.join("episodes");
    std::fs::create_dir_all(&dir).map_err(io(&dir))?;
    let mut eval = Evaluation::new(Protocol::default())?;
    let mut ends = Evaluation::with_metrics(Protocol::default(), outcome_metrics())?;
    for split in Split::ALL {
        let path = dir.join(format!("{policy}-{}.jsonl", split.as_str()));
        let of_split: Vec<&Episode> = episodes.iter().filter(|e| e.split == split).collect();
        // Written whole or not at all (a full disk or a signal mid-write).
        let mut bytes = Vec::new();
        write_episodes(&mut bytes, of_split.iter().copied())
            .and_then(|()| forefly_metrics::write_atomic(&path, &bytes))
            .map_err(io(&path))?;
        for e in of_split {
            eval.add(e)?;
            ends.add(e)?;
        }
    }
    Ok(PolicyReport {
        metrics: eval.report(),
        outcomes: ends.report(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_deterministic_baseline_flies_the_same_episodes_on_threads_as_in_order() {
        let specs = EvalSet::all(2).specs().expect("specs");
        let mut done = 0;
        let parts = evaluate_baseline(Baseline::Bearing, &specs, 0, |_| done += 1).expect("fly");
        assert_eq!((parts.len(), done), (specs.len(), specs.len()));
        let config = EnvConfig {
            render: false,
            ..EnvConfig::default()
        };
        let mut policy = Baseline::Bearing.policy(0, &config);
        let mut env = SimEnv::new(config).expect("env");
        for (spec, got) in specs.iter().zip(&parts) {
            let want = forefly_sim::rollout(&mut env, policy.as_mut(), spec).expect("fly");
            assert_eq!(got.id, spec.id);
            assert_eq!(got.path, want.path, "{}", spec.id);
            assert_eq!((got.stopped, got.collided), (want.stopped, want.collided));
        }
    }

    #[test]
    fn a_flight_flies_split_by_split_with_the_whole_lists_pairing() {
        let specs = EvalSet::all(3).specs().expect("specs");
        for inputs in [Inputs::TRUE, Inputs::SHUFFLED, Inputs::BLANK] {
            let parts = flight_parts(&specs, inputs);
            let splits: Vec<Split> = parts.iter().map(|p| p[0].split).collect();
            assert_eq!(splits, Split::ALL.to_vec());
            assert!(
                parts
                    .iter()
                    .all(|p| p.len() == 3 && p.iter().all(|s| s.split == p[0].split))
            );
            assert_eq!(parts.concat(), inputs.specs(&specs), "{inputs:?}");
            // A split flown alone is paired as in the whole list.
            assert_eq!(flight_parts(&specs[6..], inputs), parts[2..].to_vec());
        }
        // A list that comes back to a split starts a new part there.
        let mixed = [specs[0].clone(), specs[3].clone(), specs[1].clone()];
        let lens: Vec<usize> = flight_parts(&mixed, Inputs::TRUE)
            .iter()
            .map(Vec::len)
            .collect();
        assert_eq!(lens, [1, 1, 1]);
        assert!(flight_parts(&[], Inputs::SHUFFLED).is_empty());
    }
}
