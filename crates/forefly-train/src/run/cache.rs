//! The run folder's cache of what every phase shares: the pretrained,
//! frozen encoder `ψ` (its file's hash keys the features) and each
//! demonstration's features, read back where an earlier (interrupted) run
//! left them.

use std::path::Path;
use std::time::Instant;

use forefly_data::{EpisodeData, Frames, SampleConfig};
use forefly_model::{
    ForeFlyConfig, InstructionTokenizer, VisualEncoder, load_weights, save_weights,
};
use forefly_sim::SemanticClass;
use serde_json::json;

use crate::data::demo::Demo;
use crate::data::recorded::recorded_demo;
use crate::error::{Result, io};
use crate::fit::detect::{DetectorConfig, pretrain_detector};
use crate::fit::pretrain::{PretrainConfig, pretrain_encoder};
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
    /// carry semantics and depth), frozen and saved; its id.
    pub(crate) fn pretrain(
        &self,
        model: &ForeFlyConfig,
        frames: &[&Frames],
        log: &mut RunLog,
    ) -> Result<(VisualEncoder, String)> {
        let (config, dev, obs) = (self.config, self.devices, self.observer);
        // A cache rebuilt on resume (it was damaged) pretrains again: its
        // earlier pretraining lines go, so the log holds one pretraining.
        log.retain(|v| v["phase"] != "pretrain")?;
        let clock = Instant::now();
        dev.train.seed(config.seed ^ 0xe4c0);
        let encoder = model.visual.init(&dev.train)?;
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
        obs.task("pretrain ψ", cfg.steps, 0);
        let phase = Phase::Pretrain.to_string();
        let encoder = pretrain_encoder(encoder, frames, &cfg, &dev.train, |l| {
            obs.advance(Some(&format!(
                "pretrain ψ semantic {:.3} depth {:.4} colour {:.3} pairs {:.3} pixels {:.3}",
                l.semantic, l.depth, l.colour, l.pairs, l.pixels
            )));
            log.write(&json!({
                "phase": phase, "step": l.step, "semantic": l.semantic, "depth": l.depth,
                "colour": l.colour, "pairs": l.pairs, "pixels": l.pixels
            }))?;
            stop_point(obs, "the pretraining of ψ")
        })?;
        obs.task_done();
        let encoder = if model.visual.detector.is_some() {
            // 5/2 of ψ's pretraining steps (3,000 by default) unless the
            // run says.
            let det = DetectorConfig {
                steps: config.detector_training_steps(),
                seed: config.seed,
                ..DetectorConfig::default()
            };
            obs.task("pretrain the pixel detector", det.steps, 0);
            let encoder = pretrain_detector(encoder, frames, &det, &dev.train, |l| {
                obs.advance(Some(&format!(
                    "pixel detector class {:.3} colour {:.3} cells {:.3}",
                    l.class, l.colour, l.cells
                )));
                log.write(&json!({
                    "phase": phase, "detector_step": l.step, "class": l.class, "colour": l.colour,
                    "cells": l.cells
                }))?;
                stop_point(obs, "the pixel detector's training")
            })?;
            obs.task_done();
            encoder
        } else {
            encoder
        };
        let encoder = encoder.frozen();
        let enc_path = self.out.join(ENCODER_FILE);
        save_weights(&encoder, &enc_path)?;
        obs.note(&format!(
            "ψ pretrained in {:.1} s ({} steps)",
            clock.elapsed().as_secs_f64(),
            cfg.steps
        ));
        Ok((encoder, encoder_id(&enc_path)?))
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
