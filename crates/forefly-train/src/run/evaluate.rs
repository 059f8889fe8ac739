//! The closed-loop evaluation of `forefly-agent` with a run's [`Observer`]
//! showing its progress: one task per policy, one unit per episode.

use burn::tensor::Device;
use forefly_agent::{Baseline, Inputs, Reflex};
use forefly_metrics::Episode;
use forefly_model::{ForeFly, InstructionTokenizer};
use forefly_sim::EpisodeSpec;

use crate::error::Result;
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
