//! One DAgger round: fly the policy on training episodes, relabel the
//! visited states with the expert's action (kept while the flight stays near
//! the route), and store the corrected demonstrations in the run folder.

use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::module::Module;
use forefly_agent::{FlightConfig, fly};
use forefly_data::SampleConfig;
use forefly_metrics::{Evaluation, Group, Protocol, Subset};
use forefly_model::ForeFly;
use forefly_sim::{EnvConfig, EpisodeSpec, SimEnv};

use crate::data::demo::Demo;
use crate::data::relabel::corrected_demo;
use crate::error::{Result, io};
use crate::run::base::Run;
use crate::run::prepare::Prepared;

impl Run<'_> {
    /// The DAgger rounds this run flies: [`crate::RunConfig::dagger_rounds`], or
    /// none when the demonstrations cannot be flown in the built-in world
    /// (recorded data that is not its own, [`Prepared::in_world`]).
    pub fn dagger_rounds(&self, prep: &Prepared) -> usize {
        if prep.in_world() {
            self.config.dagger_rounds
        } else {
            0
        }
    }
}

/// The corrected demonstrations a finished round left in `dir`, in file
/// order.
pub(crate) fn read_round(
    dir: &Path,
    encoder_id: &str,
    d: usize,
    cfg: &SampleConfig,
) -> Result<Vec<Demo>> {
    let mut stems: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(io(dir))?
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    stems.sort();
    stems
        .iter()
        .map(|p| Demo::load(&p.with_extension(""), encoder_id, d, cfg))
        .collect()
}

/// Flies `model` on round `round`'s slice of the training episodes and keeps
/// the corrected states (written to `dir`, marked complete by `dir/done`).
pub(crate) fn dagger_round(
    run: &Run<'_>,
    prep: &Prepared,
    model: &ForeFly,
    dir: &Path,
    round: usize,
) -> Result<Vec<Demo>> {
    let obs = run.observer;
    let clock = Instant::now();
    let _ = std::fs::remove_dir_all(dir);
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let n = run.config.dagger_episodes.min(prep.specs.len());
    // Each round flies another slice of the training episodes.
    let specs: Vec<EpisodeSpec> = (0..n)
        .map(|k| prep.specs[((round - 1) * n + k) % prep.specs.len()].clone())
        .collect();
    let valid = model.valid();
    obs.task(&format!("dagger{round} flights"), specs.len(), 0);
    let rollouts = fly(
        &valid,
        &prep.tokenizer,
        &specs,
        &FlightConfig {
            reflex: run.config.reflex,
            ..FlightConfig::for_model(&valid)?
        },
        &run.devices.plain,
        |_| obs.advance(None),
    )?;
    obs.task_done();
    let mut env = SimEnv::new(EnvConfig {
        render: false,
        ..EnvConfig::default()
    })?;
    let mut demos = Vec::with_capacity(rollouts.len());
    let mut states = 0;
    for r in &rollouts {
        match corrected_demo(
            r,
            &mut env,
            &SampleConfig::default(),
            run.config.dagger_max_deviation_m,
            run.config.dagger_target_margin_m,
        ) {
            Ok(demo) => {
                states += demo.samples.len();
                demo.save(&dir.join(&demo.id), &prep.encoder_id)?;
                demos.push(demo);
            }
            Err(e) => obs.note(&format!("dagger{round}: {} skipped: {e}", r.spec.id)),
        }
    }
    let done = dir.join("done");
    std::fs::write(&done, b"").map_err(io(&done))?;
    let mut eval = Evaluation::new(Protocol::default())?;
    for r in &rollouts {
        eval.add(&r.episode)?;
    }
    let sr = eval
        .report()
        .value(Group::Seen, Subset::Full, "sr")
        .unwrap_or(0.0);
    obs.note(&format!(
        "dagger{round}: {} flights (SR {sr:.1} % on these training episodes), {states} corrected states, {:.1} s",
        rollouts.len(),
        clock.elapsed().as_secs_f64()
    ));
    Ok(demos)
}
