//! The run folder's cache of what every phase shares: the pretrained,
//! frozen encoder `ψ` (its file's hash keys the features) and each
//! demonstration's features, read back where an earlier (interrupted) run
//! left them.

use std::path::Path;
use std::sync::atomic::{AtomicU8, Ordering};
use std::time::Instant;

use forefly_agent::thread_pools;
use forefly_data::{EpisodeData, Frames, SampleConfig};
use forefly_model::{
    ForeFlyConfig, InstructionTokenizer, PixelDetector, VisualEncoder, load_weights, save_weights,
};
use forefly_sim::SemanticClass;
use serde_json::json;

use crate::data::demo::Demo;
use crate::data::recorded::recorded_demo;
use crate::error::{Result, TrainError, io};
use crate::fit::detect::train_detector;
use crate::fit::detect_config::DetectorConfig;
use crate::fit::pretrain::{PretrainConfig, pretrain_encoder_then};
use crate::observer::stop_point;
use crate::phase::Phase;
use crate::run::base::Run;
use crate::run::run_log::RunLog;

/// The encoder file in a run folder.
pub const ENCODER_FILE: &str = "encoder.safetensors";
/// The feature cache folder in a run folder.
pub const FEATURES_DIR: &str = "features";

/// FNV-1a of `bytes`: identifies an encoder file.
fn fnv(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

fn encoder_id(path: &Path) -> Result<String> {
    Ok(format!(
        "{:016x}",
        fnv(&forefly_metrics::read_regular_binary(path).map_err(io(path))?)
    ))
}

/// The encoder and the demonstrations of `ids` an earlier run cached, when
/// every file is there.
pub(crate) struct Cached {
    pub(crate) encoder: VisualEncoder,
    pub(crate) encoder_id: String,
    pub(crate) demos: Vec<Demo>,
}

impl Run<'_> {
    pub(crate) fn cached(&self, model: &ForeFlyConfig, ids: &[&str]) -> Result<Option<Cached>> {
        let enc_path = self.out.join(ENCODER_FILE);
        let feat_dir = self.out.join(FEATURES_DIR);
        std::fs::create_dir_all(&feat_dir).map_err(io(&feat_dir))?;
        let all = enc_path.is_file()
            && ids
                .iter()
                .all(|id| feat_dir.join(format!("{id}.json")).is_file());
        if !all {
            return Ok(None);
        }
        // A cache that does not read back whole (a truncated or corrupted
        // file: the features carry a checksum) is rebuilt, never reused.
        let read = || -> Result<(VisualEncoder, String, Vec<Demo>)> {
            let encoder =
                load_weights(model.visual.init(&self.devices.train)?, &enc_path)?.frozen();
            let encoder_id = encoder_id(&enc_path)?;
            let demos = ids
                .iter()
                .map(|id| {
                    Demo::load(
                        &feat_dir.join(id),
                        &encoder_id,
                        model.llm.d_model,
                        &SampleConfig::default(),
                    )
                })
                .collect::<Result<Vec<_>>>()?;
            Ok((encoder, encoder_id, demos))
        };
        let (encoder, encoder_id, demos) = match read() {
            Ok(read) => read,
            Err(e) => {
                self.observer.note(&format!(
                    "the cache in {} is damaged ({e}): rebuilding it",
                    self.out.display()
                ));
                return Ok(None);
            }
        };
        self.observer.note(&format!(
            "reusing {} demonstrations and the encoder in {}",
            demos.len(),
            self.out.display()
        ));
        Ok(Some(Cached {
            encoder,
            encoder_id,
            demos,
        }))
    }

    /// `ψ` initialised from the run's seed, pretrained on `frames` (which
    /// carry semantics and depth), frozen and saved; its id. The pixel
    /// detector (where the encoder has one), which `ψ`'s pretraining never
    /// trains, trains on a thread of its own beside it (on the process's
    /// rayon pool; `ψ` on a pool of half the cores, then any
    /// [`pretrain_beside`](Self::pretrain_beside) work): the detector's
    /// 3,000 steps are the longer part. The weights are bit for bit those
    /// of training one after the other (each draws its own batches; the
    /// initial values are drawn as before, see below); the detector's log
    /// lines follow `ψ`'s.
    pub(crate) fn pretrain(
        &self,
        model: &ForeFlyConfig,
        frames: &[&Frames],
        log: &mut RunLog,
    ) -> Result<(VisualEncoder, String)> {
        self.pretrain_beside(model, frames, log, (0, || Ok(())))
            .map(|(encoder, id, ())| (encoder, id))
    }

    /// [`pretrain`](Self::pretrain), and `beside.1` run on `ψ`'s thread once
    /// `ψ` is trained, while the detector still trains (work that needs
    /// neither: the perturbed flights); `beside.0` units of it are counted
    /// in the task's progress (it advances them itself).
    pub(crate) fn pretrain_beside<T: Send>(
        &self,
        model: &ForeFlyConfig,
        frames: &[&Frames],
        log: &mut RunLog,
        beside: (usize, impl FnOnce() -> Result<T> + Send),
    ) -> Result<(VisualEncoder, String, T)> {
        let (config, dev, obs) = (self.config, self.devices, self.observer);
        let (beside_units, beside) = beside;
        // A cache rebuilt on resume (it was damaged) pretrains again: its
        // earlier pretraining lines go, so the log holds one pretraining.
        log.retain(|v| v["phase"] != "pretrain")?;
        let clock = Instant::now();
        dev.train.seed(config.seed ^ 0xe4c0);
        let encoder = model.visual.init(&dev.train)?;
        let size = encoder.image_size();
        let with_detector = model.visual.detector.is_some();
        let cfg = PretrainConfig {
            steps: config.pretrain_steps,
            batch: 64,
            lr: 1e-3,
            classes: SemanticClass::COUNT,
            depth_weight: 4.0,
            colour_weight: config.colour_weight,
            pixel_weight: 1.0,
            seed: config.seed,
        };
        // 5/2 of ψ's pretraining steps (3,000 by default) unless the run says.
        let det_cfg = DetectorConfig {
            steps: config.detector_training_steps(),
            final_lr_ratio: config.detector_final_lr,
            flips: config.detector_flips,
            seed: config.seed,
            // The run's replicas: both cores once ψ's core is free (history 37).
            replicas: config.replicas,
            ..DetectorConfig::default()
        };
        let det_steps = if with_detector { det_cfg.steps } else { 0 };
        obs.task(
            if with_detector {
                "pretrain ψ and the pixel detector"
            } else {
                "pretrain ψ"
            },
            cfg.steps + det_steps + beside_units,
            0,
        );
        let phase = Phase::Pretrain.to_string();
        let pools = thread_pools(2)?;
        // Which side failed first (0: neither, 1: ψ, 2: the detector): the
        // other stops at its next step, and the first one's error is the
        // run's.
        let failed = AtomicU8::new(0);
        let sibling = |who: u8| {
            let other = failed.load(Ordering::Relaxed);
            if other != 0 && other != who {
                return Err(other_half_failed());
            }
            Ok(())
        };
        let fail = |who: u8| {
            let _ = failed.compare_exchange(0, who, Ordering::Relaxed, Ordering::Relaxed);
        };
        // burn draws a parameter's initial values from the device's one
        // seeded stream when the parameter is first used: the detector is
        // taken out of the encoder after ψ's first step (which draws them
        // all, the detector's too), so every draw comes in the order of
        // training one after the other.
        let (hand_over, handed) = std::sync::mpsc::channel::<PixelDetector>();
        let mut hand_over = Some(hand_over);
        let mut take_detector = move |e: VisualEncoder| {
            let (e, det) = e.take_detector();
            if let (Some(tx), Some(det)) = (hand_over.take(), det) {
                // The receiver only goes with its thread, after this.
                let _ = tx.send(det);
            }
            e
        };
        let (psi, det) = std::thread::scope(|scope| {
            let det_job = with_detector.then(|| {
                let (det_cfg, phase, sibling, fail) = (&det_cfg, &phase, &sibling, &fail);
                scope.spawn(move || {
                    // None: ψ failed before its first step ended.
                    let Ok(det) = handed.recv() else {
                        return Err(other_half_failed());
                    };
                    let secs = Instant::now();
                    let mut lines = Vec::new();
                    let r = train_detector(det, size, frames, det_cfg, &dev.train, |l| {
                        obs.advance(Some(&format!(
                            "pixel detector class {:.3} colour {:.3} cells {:.3}",
                            l.class, l.colour, l.cells
                        )));
                        lines.push(json!({
                            "phase": phase, "detector_step": l.step, "class": l.class,
                            "colour": l.colour, "cells": l.cells
                        }));
                        sibling(2)?;
                        stop_point(obs, "the pixel detector's training")
                    });
                    if r.is_err() {
                        fail(2);
                    }
                    r.map(|d| (d, lines, secs.elapsed().as_secs_f64()))
                })
            });
            let secs = Instant::now();
            let psi = pools[0].install(|| {
                pretrain_encoder_then(encoder, frames, &cfg, &dev.train, |l| {
                    obs.advance(Some(&format!(
                        "pretrain ψ semantic {:.3} depth {:.4} colour {:.3} pairs {:.3} pixels {:.3}",
                        l.semantic, l.depth, l.colour, l.pairs, l.pixels
                    )));
                    log.write(&json!({
                        "phase": phase, "step": l.step, "semantic": l.semantic, "depth": l.depth,
                        "colour": l.colour, "pairs": l.pairs, "pixels": l.pixels
                    }))?;
                    sibling(1)?;
                    stop_point(obs, "the pretraining of ψ")
                }, &mut take_detector)
            });
            // A failed ψ drops the sender: the detector's thread ends.
            drop(take_detector);
            let psi = psi.map(|e| (e, secs.elapsed().as_secs_f64()));
            // The side job on ψ's core while the detector trains.
            let psi = psi.and_then(|(e, s)| {
                sibling(1)?;
                Ok((e, s, beside()?))
            });
            if psi.is_err() {
                fail(1);
            }
            let det = det_job.map(|h| {
                h.join().unwrap_or(Err(TrainError::WorkerPanicked {
                    what: "the pixel detector's training",
                }))
            });
            (psi, det)
        });
        obs.task_done();
        // The half that failed first gives the error.
        let (encoder, psi_s, side, det) =
            match (psi, det.transpose(), failed.load(Ordering::Relaxed)) {
                (_, Err(e), 2) | (Err(e), _, _) => return Err(e),
                (Ok((encoder, s, side)), det, _) => (encoder, s, side, det?),
            };
        let (encoder, timing) = match det {
            Some((det, lines, det_s)) => {
                for line in &lines {
                    log.write(line)?;
                }
                (
                    encoder.with_detector(det),
                    format!(
                        "ψ {} steps in {psi_s:.1} s, the pixel detector {} steps in {det_s:.1} s, side by side",
                        cfg.steps, det_cfg.steps
                    ),
                )
            }
            None => (encoder, format!("{} steps", cfg.steps)),
        };
        let encoder = encoder.frozen();
        let enc_path = self.out.join(ENCODER_FILE);
        save_weights(&encoder, &enc_path)?;
        obs.note(&format!(
            "ψ pretrained in {:.1} s ({timing})",
            clock.elapsed().as_secs_f64()
        ));
        Ok((encoder, encoder_id(&enc_path)?, side))
    }

    /// Encodes `ep` with `encoder` (plain device) into a demonstration,
    /// cached on disk under the encoder's `id`.
    pub(crate) fn encode_demo(
        &self,
        ep: &EpisodeData,
        prep: (&VisualEncoder, &InstructionTokenizer, &str),
    ) -> Result<Demo> {
        let (encoder, tokenizer, id) = prep;
        let demo = recorded_demo(
            ep,
            encoder,
            tokenizer,
            &self.devices.plain,
            &SampleConfig::default(),
        )?;
        demo.save(&self.out.join(FEATURES_DIR).join(&demo.id), id)?;
        Ok(demo)
    }
}

/// The error of the half of the pretraining (ψ or the pixel detector) that
/// stops because the other half failed (whose error is the run's).
fn other_half_failed() -> TrainError {
    TrainError::Stopped {
        during: "pretraining (the other half of it failed)".into(),
    }
}
