//! The whole run behind `cargo xtask train`, as one library call:
//! demonstrations -> `ψ` pretraining -> feature cache -> stage 1 -> stage 2
//! -> DAgger -> closed-loop evaluation beside the Random, Fixed and
//! guidance-only Bearing baselines, everything written to the run folder:
//!
//! | path | what |
//! |---|---|
//! | `train.jsonl` | one line per pretraining and training step |
//! | `encoder.safetensors`, `features/` | the frozen `ψ` and its feature cache |
//! | `checkpoints/` | resumable training checkpoints |
//! | `dagger/round-<r>/` | each round's corrected demonstrations |
//! | `model/`, `model-no-dagger/` | the trained network before and after DAgger |
//! | `model-last/` | with `ema_decay > 0`, where `model/` is the last phase's weight average: the last step's weights (flown on the held-out training episodes as `forefly-last`) |
//! | `episodes/<policy>-<split>.jsonl` | every evaluated flight (`holdout-<policy>-seen.jsonl`: the held-out training episodes) |
//! | `results.json` | the reports of every policy, how their episodes ended (`outcomes`), the held-out training episodes (`holdout`: what to tune on), the run's settings and timings |

use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::module::Module;
use forefly_agent::{Baseline, Inputs};
use forefly_agent::{EvalSet, PolicyReport, write_policy_episodes};
use forefly_model::{DeviceChoice, ForeFly, Preset};
use serde_json::{Value, json};

use crate::error::{Result, TrainError, io};
use crate::fit::checkpoint::LATEST_FILE;
use crate::fit::devices::Devices;
use crate::observer::Observer;
use crate::phase::Phase;
use crate::run::base::{CHECKPOINTS_DIR, LAST_DIR, NO_DAGGER_DIR, Run};
use crate::run::cache::ENCODER_FILE;
use crate::run::evaluate::{Flight, Pilot, fly_together};
use crate::run::lock::RunLock;
use crate::run::run_config::RunConfig;
use crate::run::run_log::RunLog;

/// The run's log file in a run folder.
pub const LOG_FILE: &str = "train.jsonl";
/// The run's results in a run folder.
pub const RESULTS_FILE: &str = "results.json";

/// What a finished run leaves besides its folder.
#[derive(Debug, Clone)]
pub struct RunOutcome {
    /// `train.jsonl`.
    pub log: PathBuf,
    /// `results.json` (`None` when evaluation was off).
    pub results: Option<PathBuf>,
    /// The reports of every evaluated policy, in table order (`forefly`,
    /// `forefly-no-dagger` with DAgger rounds, `random`, `fixed`,
    /// `bearing`).
    pub reports: Vec<(String, PolicyReport)>,
    /// Seconds per part of the run, then `total`.
    pub timings: Vec<(String, f64)>,
}

/// Trains and evaluates `config` on `devices` into the folder `out`,
/// continuing its latest checkpoint when `resume` (a folder holding a run
/// is refused otherwise). See the module docs for what lands where.
pub fn train_and_evaluate(
    config: &RunConfig,
    devices: &Devices,
    out: &Path,
    resume: bool,
    observer: &dyn Observer,
) -> Result<RunOutcome> {
    let started = Instant::now();
    config.validate()?;
    if config.preset == Preset::Paper && devices.choice != DeviceChoice::Wgpu {
        return Err(TrainError::InvalidRun {
            field: "preset",
            value: config.preset.to_string(),
            reason: "the paper's dimensions need a GPU (device wgpu)",
        });
    }
    let model_cfg = config.model_config()?;
    // One writer per folder, held to the end of the run (a second `train`,
    // `--resume` or not, on a live run's folder is refused here).
    let _lock = RunLock::acquire(out)?;
    let ckpt = out.join(CHECKPOINTS_DIR).join(LATEST_FILE);
    if !resume && ckpt.is_file() {
        return Err(TrainError::RunExists {
            dir: out.to_path_buf(),
        });
    }
    let run = Run {
        config,
        devices,
        out,
        resume,
        observer,
    };
    let log_path = out.join(LOG_FILE);
    let resume_point = run.resume_point()?.map(|(_, p)| p);
    // On resume, keep the log lines the checkpoint holds (and the
    // pretraining's, when its encoder is reused).
    let encoder_kept = out.join(ENCODER_FILE).is_file();
    let mut log = RunLog::open(&log_path, |v| match &resume_point {
        None => false,
        Some(p) => {
            let phase = v["phase"].as_str().and_then(|s| s.parse::<Phase>().ok());
            let step = v["step"].as_u64().unwrap_or(u64::MAX) as usize;
            match phase {
                Some(Phase::Pretrain) => encoder_kept,
                Some(phase) => phase < p.phase || (phase == p.phase && step < p.step),
                None => false,
            }
        }
    })?;
    let prep = run.prepare(&model_cfg, &mut log)?;
    let mut timings = prep.timings.clone();
    let clock = Instant::now();
    let model = run.train_model(&model_cfg, &prep, &mut log)?;
    timings.push(("train".into(), clock.elapsed().as_secs_f64()));
    let world_eval = prep
        .recorded
        .as_ref()
        .is_none_or(|r| r.layout == forefly_data::DatasetLayout::Episodes.as_str());
    if config.evaluate && !world_eval {
        observer.note(
            "closed-loop evaluation skipped: it flies the built-in world, and this model was trained on TravelUAV data (evaluate it open loop: cargo xtask eval --checkpoint RUN/model --data DIR)",
        );
    }
    if !config.evaluate || !world_eval {
        timings.push(("total".into(), started.elapsed().as_secs_f64()));
        return Ok(RunOutcome {
            log: log_path,
            results: None,
            reports: Vec::new(),
            timings,
        });
    }
    let clock = Instant::now();
    let specs = EvalSet::all(config.eval_episodes).specs()?;
    // The other networks the run saved: before DAgger (flown on the
    // evaluation episodes too), and the last step's weights beside a weight
    // average (on the held-out training episodes alone: what the average
    // adds is a choice, tuned there; `cargo xtask eval --checkpoint
    // RUN/model-last` flies the rest).
    let mut others: Vec<(&str, ForeFly, bool)> = Vec::new();
    for (name, dir, saved, on_eval) in [
        (
            "forefly-no-dagger",
            NO_DAGGER_DIR,
            run.dagger_rounds(&prep) > 0,
            true,
        ),
        ("forefly-last", LAST_DIR, config.ema_decay > 0.0, false),
    ] {
        if saved {
            let m = forefly_model::load_checkpoint(&out.join(dir), &devices.plain)?.1;
            others.push((name, m, on_eval));
        }
    }
    let trained = model.valid();
    let held_out = !prep.holdout_specs.is_empty() && prep.in_world();
    // The evaluation's flights (the input ablations: another episode's
    // instruction, blank views), then the held-out training episodes: the
    // numbers to tune on (the evaluation episodes are for the final
    // tables). Flown two at a time; reported in this order.
    let on_eval = |name: &'static str, pilot| Flight::new(name, pilot, &specs);
    let mut flights = vec![
        on_eval("forefly", Pilot::Model(&trained, Inputs::TRUE)),
        on_eval("forefly-shuffled", Pilot::Model(&trained, Inputs::SHUFFLED)),
        on_eval("forefly-blank", Pilot::Model(&trained, Inputs::BLANK)),
    ];
    for (name, m, _) in others.iter().filter(|o| o.2) {
        flights.push(on_eval(name, Pilot::Model(m, Inputs::TRUE)));
    }
    for baseline in [
        Baseline::Random,
        Baseline::Fixed,
        Baseline::Bearing,
        Baseline::BearingAvoid,
    ] {
        flights.push(on_eval(baseline.as_str(), Pilot::Baseline(baseline)));
    }
    let evaluated = flights.len();
    if held_out {
        let models = std::iter::once(("forefly", &trained))
            .chain(others.iter().map(|(name, m, _)| (*name, m)));
        for (name, m) in models {
            let pilot = Pilot::Model(m, Inputs::TRUE);
            flights.push(Flight::new(name, pilot, &prep.holdout_specs));
        }
        let pilot = Pilot::Baseline(Baseline::Bearing);
        flights.push(Flight::new("bearing", pilot, &prep.holdout_specs));
    }
    let flown = fly_together(
        &flights,
        &prep.tokenizer,
        config.reflex,
        &devices.plain,
        config.seed,
        observer,
        "eval",
    )?;
    let mut reports: Vec<(String, PolicyReport)> = Vec::new();
    let mut holdout: Vec<(String, PolicyReport)> = Vec::new();
    for (k, (flight, (episodes, secs))) in flights.iter().zip(flown).enumerate() {
        if k < evaluated {
            let report = write_policy_episodes(out, flight.name, &episodes)?;
            timings.push((format!("eval_{}", flight.name), secs));
            reports.push((flight.name.to_owned(), report));
        } else {
            let file = format!("holdout-{}", flight.name);
            let report = write_policy_episodes(out, &file, &episodes)?;
            timings.push((format!("held_out_{}", flight.name), secs));
            holdout.push((flight.name.to_owned(), report));
        }
    }
    if held_out {
        let sr = |r: &PolicyReport| {
            r.metrics
                .value(
                    forefly_metrics::Group::Seen,
                    forefly_metrics::Subset::Full,
                    "sr",
                )
                .unwrap_or(0.0)
        };
        let rates: Vec<String> = holdout
            .iter()
            .map(|(name, r)| format!("{name} SR {:.1} %", sr(r)))
            .collect();
        observer.note(&format!(
            "{} held-out training episodes: {}",
            prep.holdout_specs.len(),
            rates.join(", ")
        ));
    }
    timings.push(("eval".into(), clock.elapsed().as_secs_f64()));
    timings.push(("total".into(), started.elapsed().as_secs_f64()));
    let results = out.join(RESULTS_FILE);
    let mut value = results_json(config, devices, &reports, &holdout, &timings);
    // The perturbed demonstrations trained on, as flown (a flight with no
    // labelled state has none).
    value["run"]["perturbed_flown"] = json!(prep.perturbed.len());
    if let Some(r) = &prep.recorded {
        value["data"] = json!({
            "dir": r.dir, "layout": r.layout, "train_episodes": r.train.len(),
            "holdout_episodes": r.holdout.len(), "unused_episodes": r.unused,
            "encoder_pretrained_on": r.encoder_pretrained_on, "in_world": r.in_world,
        });
    }
    let text = serde_json::to_string_pretty(&value).map_err(|e| TrainError::Json {
        path: results.clone(),
        reason: e.to_string(),
    })?;
    forefly_metrics::write_atomic(&results, text.as_bytes()).map_err(io(&results))?;
    observer.note(&format!(
        "wrote {} ({:.0} s in all)",
        results.display(),
        started.elapsed().as_secs_f64()
    ));
    Ok(RunOutcome {
        log: log_path,
        results: Some(results),
        reports,
        timings,
    })
}

/// `results.json`: each policy's report (key with `_` for `-`), how their
/// episodes ended (`outcomes`), the held-out training episodes' reports
/// (`holdout`, to tune on), then `run`.
fn results_json(
    config: &RunConfig,
    devices: &Devices,
    reports: &[(String, PolicyReport)],
    holdout: &[(String, PolicyReport)],
    timings: &[(String, f64)],
) -> Value {
    let mut results = serde_json::Map::new();
    for (name, r) in reports {
        results.insert(name.replace('-', "_"), r.metrics.to_json());
    }
    results.insert(
        "outcomes".into(),
        Value::Object(
            reports
                .iter()
                .map(|(name, r)| (name.replace('-', "_"), r.outcomes.to_json()))
                .collect(),
        ),
    );
    results.insert(
        "holdout".into(),
        Value::Object(
            holdout
                .iter()
                .map(|(name, r)| (name.replace('-', "_"), r.metrics.to_json()))
                .collect(),
        ),
    );
    results.insert(
        "run".into(),
        json!({
            "preset": config.preset.as_str(), "episodes": config.episodes,
            "holdout_episodes": config.holdout_episodes,
            "eval_episodes": config.eval_episodes,
            "epochs": config.epochs, "batch": config.batch, "lr": config.lr,
            "pretrain_steps": config.pretrain_steps, "colour_weight": config.colour_weight,
            "stem_channels": config.stem_channels, "detector": config.detector,
            "detector_steps": config.detector_training_steps(),
            "detector_final_lr": config.detector_final_lr,
            "detector_dilations": config.detector_dilations,
            "detector_hidden": config.detector_hidden, "detector_flips": config.detector_flips,
            "word_pointers": config.word_pointers, "reflex": config.reflex,
            "stop_repeat": config.stop_repeat,
            "turn_repeat": config.turn_repeat, "detour_repeat": config.detour_repeat, "direction_weight": config.direction_weight,
            "target_probe_weight": config.target_probe_weight,
            "grounding_weight": config.grounding_weight, "grounding_cells": config.grounding_cells,
            "perturbed_episodes": config.perturbed_episodes, "perturb_deg": config.perturb_deg,
            "dagger_rounds": config.dagger_rounds,
            "dagger_episodes": config.dagger_episodes, "dagger_epochs": config.dagger_epochs,
            "dagger_lr": config.dagger_peak_lr(),
            "dagger_max_deviation_m": config.dagger_max_deviation_m,
            "dagger_target_margin_m": config.dagger_target_margin_m, "ema_decay": config.ema_decay,
            "keep_stage1_decoder": config.keep_stage1_decoder,
            "priming_starts_closed": config.priming_starts_closed,
            "device": devices.describe(), "seed": config.seed, "guidance": config.guidance,
            "landing_notice": config.landing_notice.as_str(),
            "timings_s": timings.iter().map(|(k, v)| (k.clone(), json!(v))).collect::<serde_json::Map<_, _>>(),
        }),
    );
    if let Some(Value::Object(run)) = results.get_mut("run") {
        run.insert("clearance".into(), json!(config.clearance));
        run.insert("near_repeat".into(), json!(config.near_repeat));
        run.insert("near_from_m".into(), json!(config.near_from_m));
        run.insert("glide_repeat".into(), json!(config.glide_repeat));
    }
    Value::Object(results)
}
