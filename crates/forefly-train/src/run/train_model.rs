//! The two training stages of Sec. 3.4 and the DAgger rounds after them:
//! stage 1 trains the network with the MLP head on `L = L_W + L_A`; stage 2
//! swaps in the configured head (FGAR) and trains on; each DAgger round flies
//! the model, labels the visited states with the expert and trains on the
//! union. Every phase checkpoints as it goes, and a resumed run repeats the
//! uninterrupted run's losses.

use std::time::Instant;

use burn::module::Module;
use forefly_agent::BatchShape;
use forefly_data::SampleConfig;
use forefly_losses::{DirectionLoss, Objective, PhraseLoss, TargetBelowLoss};
use forefly_model::{ForeFly, ForeFlyConfig, HeadStart, HeadVariant, save_checkpoint};
use serde_json::json;

use crate::data::demo::Demo;
use crate::error::{Result, TrainError, io};
use crate::fit::average::WeightAverage;
use crate::fit::checkpoint::{LATEST_FILE, load_train_checkpoint, save_train_checkpoint};
use crate::fit::open_loop::open_loop;
use crate::fit::schedule::Schedule;
use crate::fit::stage::{Stage, StageConfig, StepLog, TrainSet, run_stage};
use crate::observer::Flow;
use crate::phase::{Phase, Progress};
use crate::run::base::{CHECKPOINTS_DIR, LAST_DIR, MODEL_DIR, NO_DAGGER_DIR, Run};
use crate::run::dagger::{dagger_round, read_round};
use crate::run::prepare::Prepared;
use crate::run::run_log::RunLog;

/// The stage settings of a phase: `epochs` over `samples`, warm-up +
/// cosine to `peak`.
fn stage_config(
    batch: usize,
    peak: f64,
    samples: usize,
    epochs: f64,
    seed: u64,
    replicas: usize,
) -> StageConfig {
    let total = ((epochs * samples as f64) / batch.max(1) as f64)
        .ceil()
        .max(1.0) as usize;
    StageConfig {
        schedule: Schedule {
            peak,
            warmup: (total / 20).clamp(1, 100),
            total,
            min_ratio: 0.05,
        },
        batch,
        grad_clip: 1.0,
        weight_decay: 0.01,
        seed,
        replicas,
    }
}

impl Run<'_> {
    /// Trains `model` through both stages and the DAgger rounds on `prep`,
    /// resuming from the run's latest checkpoint when [`Run::resume`]; saves
    /// the result in `out/model` (and the model before DAgger in
    /// `out/model-no-dagger`) and returns it. With a weight average
    /// ([`crate::RunConfig::ema_decay`]) the result is the last phase's average
    /// (off the graph), the last step's weights going to `out/model-last`.
    /// Every step goes to `log`.
    pub fn train_model(
        &self,
        model: &ForeFlyConfig,
        prep: &Prepared,
        log: &mut RunLog,
    ) -> Result<ForeFly> {
        let (config, dev, obs) = (self.config, self.devices, self.observer);
        let ckpt_root = self.out.join(CHECKPOINTS_DIR);
        std::fs::create_dir_all(&ckpt_root).map_err(io(&ckpt_root))?;
        let (mut resume, skipped) = self.resume_point_skipping()?;
        for damaged in &skipped {
            obs.note(&format!("passing over a damaged checkpoint: {damaged}"));
        }
        // `latest` names the checkpoint resumed from, so the next save keeps
        // it as the one before and removes the damaged ones.
        if let (Some((dir, _)), false) = (&resume, skipped.is_empty())
            && let Some(name) = dir.file_name()
        {
            let pointer = ckpt_root.join(LATEST_FILE);
            forefly_metrics::write_atomic(&pointer, name.as_encoded_bytes())
                .map_err(io(&pointer))?;
        }
        if let Some((dir, p)) = &resume {
            obs.note(&format!(
                "resuming from {} ({} step {})",
                dir.display(),
                p.phase,
                p.step
            ));
        }
        let mut objective = Objective::paper();
        if config.direction_weight > 0.0 {
            objective = objective.with(config.direction_weight, DirectionLoss);
        }
        if config.grounding_weight > 0.0 {
            objective = objective
                .with(config.grounding_weight, TargetBelowLoss)
                .with(config.grounding_weight, PhraseLoss);
        } else if config.target_probe_weight > 0.0 {
            objective = objective.with(config.target_probe_weight, TargetBelowLoss);
        }
        let sample_cfg = SampleConfig::default();
        let d = model.llm.d_model;
        let mut extra: Vec<Demo> = Vec::new();
        let mut current: Option<ForeFly> = None;
        // The weight average of the last phase that kept one.
        let mut last_average: Option<ForeFly> = None;
        let rounds = self.dagger_rounds(prep);
        if rounds < config.dagger_rounds {
            obs.note(&format!(
                "DAgger skipped ({} rounds asked): the expert needs the simulator, and this data is not the built-in world's",
                config.dagger_rounds
            ));
        }
        for phase in Phase::training(rounds) {
            let phase_cfg = match phase {
                Phase::Stage1 => model.clone().with_head(HeadVariant::Mlp),
                _ => model.clone(),
            };
            // Started before the interruption: its inputs are on disk.
            let replay = resume.as_ref().is_some_and(|(_, p)| phase <= p.phase);
            if let Some(round) = phase.dagger_round() {
                let dir = self.out.join("dagger").join(format!("round-{round}"));
                if replay {
                    if !dir.join("done").is_file() {
                        return Err(TrainError::Checkpoint {
                            path: dir,
                            reason: format!("incomplete; cannot resume DAgger round {round}"),
                        });
                    }
                    extra.extend(read_round(&dir, &prep.encoder_id, d, &sample_cfg)?);
                } else {
                    let Some(m) = current.as_ref() else {
                        return Err(TrainError::Checkpoint {
                            path: ckpt_root,
                            reason: format!("{phase} has no model to fly"),
                        });
                    };
                    // The policy so far: the phase's average when kept.
                    let flown = last_average.as_ref().unwrap_or(m);
                    if round == 1 {
                        save_checkpoint(&self.out.join(NO_DAGGER_DIR), model, flown)?;
                    }
                    extra.extend(dagger_round(self, prep, flown, &dir, round)?);
                }
            }
            if resume.as_ref().is_some_and(|(_, p)| phase < p.phase) {
                continue;
            }
            // The expert's demonstrations, its perturbed ones, and in a
            // DAgger round the corrected states of the rounds so far.
            let dagger = if phase.dagger_round().is_some() {
                &extra[..]
            } else {
                &[]
            };
            let set = TrainSet::from_demos(prep.demos.iter().chain(&prep.perturbed).chain(dagger))
                .with_stops_repeated(config.stop_repeat)
                .with_turns_repeated(config.turn_repeat)
                .with_detours_repeated(config.detour_repeat)
                .with_near_repeated(config.near_repeat, config.near_from_m)
                .with_glides_repeated(config.glide_repeat);
            let (epochs, peak) = match phase {
                Phase::Stage1 => (config.epochs / 3.0, config.lr),
                Phase::Stage2 => (config.epochs, config.lr),
                _ => (config.dagger_epochs, config.dagger_peak_lr()),
            };
            let cfg = stage_config(
                config.batch,
                peak,
                set.len(),
                epochs,
                config.seed ^ ((phase.index() as u64) << 8),
                config.replicas,
            );
            let (mut m, mut optim, first, saved_average) = match resume.take() {
                Some((dir, _)) => {
                    let r = load_train_checkpoint(&dir, cfg.optimizer(), &dev.train)?;
                    if r.progress.done {
                        current = Some(r.model);
                        last_average = r.average;
                        continue;
                    }
                    (r.model, r.optim, r.progress.step, r.average)
                }
                None => (
                    self.begin_phase(phase, &phase_cfg, current.take(), prep)?,
                    cfg.optimizer(),
                    0,
                    None,
                ),
            };
            let mut average = match (self.keeps_average(phase), saved_average) {
                (false, _) => None,
                (true, Some(a)) => Some(WeightAverage::resume(a, config.ema_decay, first)),
                (true, None) if first == 0 => Some(WeightAverage::new(&m, config.ema_decay)),
                (true, None) => {
                    return Err(TrainError::Checkpoint {
                        path: ckpt_root,
                        reason: format!(
                            "{phase} step {first} has no weight average (average.bpk), but this run keeps one (ema_decay {}): resume with the options the run was started with (--ema-decay 0 for a run started without an average)",
                            config.ema_decay
                        ),
                    });
                }
            };
            let total = cfg.schedule.total;
            let name = phase.to_string();
            obs.task(&name, total, first);
            let clock = Instant::now();
            let every = config.checkpoint_every.max(1);
            let stage = Stage {
                set: &set,
                objective: &objective,
                config: cfg,
                shape: BatchShape::for_model(&m)?,
            };
            m = run_stage(
                m,
                &stage,
                &mut optim,
                first..total,
                &dev.replica_devices,
                |m, o, l: &StepLog| {
                    let rate =
                        (l.step + 1 - first) as f64 / clock.elapsed().as_secs_f64().max(1e-9);
                    let terms: String = l
                        .terms
                        .iter()
                        .map(|(n, v)| format!(" {n} {v:.3}"))
                        .collect();
                    obs.advance(Some(&format!("{name} loss {:.3}{terms}", l.loss)));
                    let mut entry = json!({"phase": name, "step": l.step, "lr": l.lr,
                        "loss": l.loss, "steps_per_s": rate});
                    for (n, v) in &l.terms {
                        entry[n.as_str()] = json!(v);
                    }
                    // A log that cannot be written (a full disk) stops the
                    // run at this step: the last checkpoint stays, and
                    // `--resume` repeats the steps after it.
                    log.write(&entry)?;
                    if let Some(a) = average.as_mut() {
                        a.update(m)?;
                    }
                    let done = l.step + 1 == total;
                    let stop = obs.stop_requested();
                    if done || stop || (l.step + 1).is_multiple_of(every) {
                        let progress = Progress {
                            phase,
                            step: l.step + 1,
                            done,
                        };
                        let a = average.as_ref().map(WeightAverage::model);
                        save_train_checkpoint(&ckpt_root, &phase_cfg, m, o, a, &progress)?;
                        if obs.checkpointed(&progress) == Flow::Stop || (stop && !done) {
                            return Err(TrainError::Interrupted {
                                phase,
                                step: l.step + 1,
                                dir: ckpt_root.clone(),
                            });
                        }
                    }
                    Ok(())
                },
            )
            .map_err(|e| match e {
                TrainError::NonFiniteLoss { .. } => TrainError::Diverged {
                    source: Box::new(e),
                    dir: ckpt_root.clone(),
                },
                TrainError::Replica { device, reason } => match dev.worker(device) {
                    Some(worker) => TrainError::WorkerLost {
                        worker: worker.to_owned(),
                        reason,
                        dir: ckpt_root.clone(),
                    },
                    None => TrainError::Replica { device, reason },
                },
                other => other,
            })?;
            obs.task_done();
            obs.note(&format!(
                "{phase}: {} steps of {} samples in {:.1} s ({} samples in the set)",
                total - first,
                config.batch,
                clock.elapsed().as_secs_f64(),
                set.len()
            ));
            last_average = average.map(WeightAverage::into_model);
            if !prep.holdout.is_empty() {
                // The phase's model (its average when kept), and the last
                // step's weights beside an average.
                let trained = m.valid();
                let models = match &last_average {
                    Some(a) => vec![
                        ("open_loop", " (average)", a),
                        ("open_loop_last", " (last step)", &trained),
                    ],
                    None => vec![("open_loop", "", &trained)],
                };
                for (key, which, net) in models {
                    let ol = open_loop(net, &prep.holdout, &dev.plain, 64)?;
                    let mut entry = json!({"phase": name});
                    entry[key] = json!(ol);
                    log.write(&entry)?;
                    obs.note(&format!(
                        "{phase}{which} on {} held-out samples: direction {:.1} deg ({:.1} at {} turns), magnitude {:.2} m, stop precision {:.2} recall {:.2} (predicted {:.2} m there), target-below precision {:.2} recall {:.2}, phrase read {:.2} (held-out classes swapped in {:.2})",
                        ol.samples,
                        ol.direction_error_deg,
                        ol.turn_direction_error_deg,
                        ol.turns,
                        ol.magnitude_error_m,
                        ol.stop_precision,
                        ol.stop_recall,
                        ol.stop_magnitude_m,
                        ol.target_precision,
                        ol.target_recall,
                        ol.phrase_accuracy,
                        ol.unseen_class_accuracy
                    ));
                }
            }
            current = Some(m);
        }
        let Some(trained) = current else {
            return Err(TrainError::Checkpoint {
                path: ckpt_root,
                reason: "no phase ran".into(),
            });
        };
        match last_average {
            Some(average) => {
                save_checkpoint(&self.out.join(MODEL_DIR), model, &average)?;
                save_checkpoint(&self.out.join(LAST_DIR), model, &trained)?;
                Ok(average)
            }
            None => {
                save_checkpoint(&self.out.join(MODEL_DIR), model, &trained)?;
                Ok(trained)
            }
        }
    }

    /// Whether `phase` keeps a weight average ([`crate::RunConfig::ema_decay`]):
    /// stage 2 and the DAgger rounds, when the decay is above 0.
    fn keeps_average(&self, phase: Phase) -> bool {
        phase != Phase::Stage1 && self.config.ema_decay > 0.0
    }

    /// The model a phase starts from: stage 1 a fresh network with the
    /// frozen pretrained encoder; stage 2 the stage-1 network with the
    /// configured head ([`ForeFly::with_stage2_head`], on the stage-1
    /// decoder with [`RunConfig::keep_stage1_decoder`]); a DAgger round the
    /// model so far.
    fn begin_phase(
        &self,
        phase: Phase,
        cfg: &ForeFlyConfig,
        previous: Option<ForeFly>,
        prep: &Prepared,
    ) -> Result<ForeFly> {
        let train = &self.devices.train;
        // Stage 1 draws from seed + 0, stage 2 from seed + 1.
        let seed = self.config.seed.wrapping_add(phase.index() as u64 - 1);
        match (phase, previous) {
            (Phase::Stage1, _) => {
                train.seed(seed);
                let mut m = cfg.init(train)?;
                m.visual = prep.encoder.clone().frozen();
                if self.config.priming_starts_closed {
                    m = m.with_priming_closed(train);
                }
                Ok(m)
            }
            (Phase::Stage2, Some(m)) => {
                train.seed(seed);
                let start = if self.config.keep_stage1_decoder {
                    HeadStart::Stage1Decoder
                } else {
                    HeadStart::Fresh
                };
                Ok(m.with_stage2_head(cfg, start, train))
            }
            (_, Some(m)) => Ok(m),
            (p, None) => Err(TrainError::Checkpoint {
                path: self.out.join(CHECKPOINTS_DIR),
                reason: format!("{p} has no model to continue"),
            }),
        }
    }
}
