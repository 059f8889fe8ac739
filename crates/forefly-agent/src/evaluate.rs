//! Closed-loop evaluation in the built-in world (TravelUAV's protocol, Sec.
//! 4.1): which episodes, the model's and the baselines' flights on them, and
//! the episode files a report is computed from.

use std::path::Path;

use burn::tensor::Device;
use forefly_metrics::{
    Episode, Evaluation, Protocol, Report, Split, outcome_metrics, write_episodes,
};
use forefly_model::{ForeFly, InstructionTokenizer};
use forefly_sim::{EnvConfig, EpisodeSpec, PlannerConfig, Purpose, SimEnv, WorldCache};

use crate::baseline::Baseline;
use crate::error::{AgentError, Result, io};
use crate::flight::{FlightConfig, fly};
use crate::inputs::Inputs;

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
    evaluate_model_with(model, tokenizer, specs, Inputs::TRUE, device, on_done)
}

/// [`evaluate_model`] with `inputs` in place of the true instruction and
/// views (an input ablation, [`Inputs`]); the records keep each episode's
/// target and route, and the instruction it was flown with.
pub fn evaluate_model_with(
    model: &ForeFly,
    tokenizer: &InstructionTokenizer,
    specs: &[EpisodeSpec],
    inputs: Inputs,
    device: &Device,
    mut on_done: impl FnMut(&Episode),
) -> Result<Vec<Episode>> {
    let flown = inputs.specs(specs);
    let config = FlightConfig {
        views: inputs.views,
        ..FlightConfig::for_model(model)?
    };
    let rollouts = fly(model, tokenizer, &flown, &config, device, |r| {
        on_done(&r.episode)
    })?;
    Ok(rollouts.into_iter().map(|r| r.episode).collect())
}

/// The episodes of a baseline on `specs` (`seed` drives the random one);
/// `on_done` is called after each episode.
pub fn evaluate_baseline(
    baseline: Baseline,
    specs: &[EpisodeSpec],
    seed: u64,
    mut on_done: impl FnMut(&Episode),
) -> Result<Vec<Episode>> {
    let mut config = EnvConfig::default();
    let mut policy = baseline.policy(seed, &config);
    config.render = policy.needs_views();
    let mut env = SimEnv::new(config)?;
    let mut out = Vec::with_capacity(specs.len());
    for spec in specs {
        let episode = forefly_sim::rollout(&mut env, policy.as_mut(), spec).map_err(|source| {
            AgentError::Episode {
                episode: spec.id.clone(),
                source,
            }
        })?;
        on_done(&episode);
        out.push(episode);
    }
    Ok(out)
}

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
