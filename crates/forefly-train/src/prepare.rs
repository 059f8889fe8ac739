//! What every training phase (and every ablation variant) of a run shares:
//! the expert demonstrations, `ψ` pretrained on their free labels and
//! frozen, and every frame's features, cached in the run folder (Sec. 3.4:
//! the frozen encoder's features are computed once).

use std::time::Instant;

use burn::module::Module;
use forefly_data::SampleConfig;
use forefly_model::{
    ForeFlyConfig, InstructionTokenizer, VisualEncoder, load_weights, save_weights,
};
use forefly_sim::{EpisodeSpec, PlannerConfig, Purpose, SemanticClass, WorldCache};
use serde_json::json;

use crate::demo::Demo;
use crate::demonstrations::{DemonstrationSet, render_demonstrations};
use crate::error::{Result, TrainError, io};
use crate::features::EpisodeFeatures;
use crate::phase::Phase;
use crate::pipeline::Run;
use crate::pretrain::{PretrainConfig, pretrain_encoder};
use crate::run_log::RunLog;

/// The encoder file in a run folder.
pub const ENCODER_FILE: &str = "encoder.safetensors";
/// The feature cache folder in a run folder.
pub const FEATURES_DIR: &str = "features";

/// Demonstrations with cached features and the frozen pretrained encoder.
#[derive(Debug, Clone)]
pub struct Prepared {
    /// The instruction tokenizer.
    pub tokenizer: InstructionTokenizer,
    /// `ψ`, pretrained and frozen (on the autodiff device).
    pub encoder: VisualEncoder,
    /// A hash of the encoder's file: the feature cache's key.
    pub encoder_id: String,
    /// The expert demonstrations, in episode order.
    pub demos: Vec<Demo>,
    /// Their episodes.
    pub specs: Vec<EpisodeSpec>,
    /// Held-out demonstrations of the training split (the episodes after
    /// `demos` in the same stream), never trained on.
    pub holdout: Vec<Demo>,
    /// Their episodes.
    pub holdout_specs: Vec<EpisodeSpec>,
    /// Seconds per step taken (`data`, `pretrain`, `features`, or `cache`).
    pub timings: Vec<(String, f64)>,
}

/// FNV-1a of `bytes`: identifies an encoder file.
fn fnv(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

fn encoder_id(path: &std::path::Path) -> Result<String> {
    Ok(format!(
        "{:016x}",
        fnv(&std::fs::read(path).map_err(io(path))?)
    ))
}

impl Run<'_> {
    /// The training episodes of this run, then the held-out ones, in order.
    pub fn training_specs(&self) -> Result<Vec<EpisodeSpec>> {
        let mut worlds = WorldCache::new(PlannerConfig::default());
        Ok(worlds.episodes(
            forefly_metrics::Split::Seen,
            Purpose::Train,
            self.config.episodes + self.config.holdout_episodes,
        )?)
    }

    /// Demonstrations, the pretrained encoder and the feature cache of a
    /// network shaped as `model`, read from the run folder where an earlier
    /// (interrupted) run left them. Pretraining steps go to `log`.
    pub fn prepare(&self, model: &ForeFlyConfig, log: &mut RunLog) -> Result<Prepared> {
        let (config, dev, obs) = (self.config, self.devices, self.observer);
        let mut timings = Vec::new();
        let tokenizer = InstructionTokenizer::builtin()?;
        let size = model.visual.image_size;
        let clock = Instant::now();
        let specs = self.training_specs()?;

        let enc_path = self.out.join(ENCODER_FILE);
        let feat_dir = self.out.join(FEATURES_DIR);
        std::fs::create_dir_all(&feat_dir).map_err(io(&feat_dir))?;
        let cached = enc_path.is_file()
            && specs
                .iter()
                .all(|s| feat_dir.join(format!("{}.json", s.id)).is_file());
        let sample_cfg = SampleConfig::default();
        let d = model.llm.d_model;
        if cached {
            let encoder = load_weights(model.visual.init(&dev.train)?, &enc_path)?.frozen();
            let encoder_id = encoder_id(&enc_path)?;
            let mut demos = specs
                .iter()
                .map(|s| Demo::load(&feat_dir.join(&s.id), &encoder_id, d, &sample_cfg))
                .collect::<Result<Vec<_>>>()?;
            let holdout = demos.split_off(config.episodes);
            let (specs, holdout_specs) = (
                specs[..config.episodes].to_vec(),
                specs[config.episodes..].to_vec(),
            );
            obs.note(&format!(
                "reusing {} demonstrations and the encoder in {}",
                demos.len(),
                self.out.display()
            ));
            timings.push(("cache".into(), clock.elapsed().as_secs_f64()));
            return Ok(Prepared {
                tokenizer,
                encoder,
                encoder_id,
                demos,
                specs,
                holdout,
                holdout_specs,
                timings,
            });
        }

        let set = DemonstrationSet::training(specs.len(), size, config.threads);
        let episodes = render_demonstrations(&set, obs, |_, ep| Ok(ep))?;
        timings.push(("data".into(), clock.elapsed().as_secs_f64()));
        obs.note(&format!(
            "{} demonstrations ({} states; the last {} held out) rendered in {:.1} s",
            episodes.len(),
            episodes.iter().map(|e| e.len()).sum::<usize>(),
            config.holdout_episodes,
            clock.elapsed().as_secs_f64()
        ));

        let clock = Instant::now();
        dev.train.seed(config.seed ^ 0xe4c0);
        let encoder = model.visual.init(&dev.train)?;
        // Pretraining sees the training demonstrations only.
        let frames: Vec<_> = episodes[..config.episodes]
            .iter()
            .map(|e| &e.frames)
            .collect();
        let cfg = PretrainConfig {
            steps: config.pretrain_steps,
            batch: 64,
            lr: 1e-3,
            classes: SemanticClass::COUNT,
            depth_weight: 4.0,
            seed: config.seed,
        };
        obs.task("pretrain ψ", cfg.steps, 0);
        let mut log_err = None;
        let phase = Phase::Pretrain.to_string();
        let encoder = pretrain_encoder(encoder, &frames, &cfg, &dev.train, |l| {
            obs.advance(Some(&format!(
                "pretrain ψ semantic {:.3} depth {:.4}",
                l.semantic, l.depth
            )));
            if let Err(e) = log.write(&json!({
                "phase": phase, "step": l.step, "semantic": l.semantic, "depth": l.depth
            })) {
                log_err.get_or_insert(e);
            }
        })?;
        obs.task_done();
        if let Some(e) = log_err {
            return Err(e);
        }
        let encoder = encoder.frozen();
        save_weights(&encoder, &enc_path)?;
        let encoder_id = encoder_id(&enc_path)?;
        timings.push(("pretrain".into(), clock.elapsed().as_secs_f64()));
        obs.note(&format!(
            "ψ pretrained in {:.1} s ({} steps)",
            clock.elapsed().as_secs_f64(),
            cfg.steps
        ));

        let clock = Instant::now();
        let plain_encoder = encoder.valid();
        obs.task("encode ψ", episodes.len(), 0);
        let mut demos = Vec::with_capacity(episodes.len());
        for (ep, spec) in episodes.iter().zip(&specs) {
            let features = EpisodeFeatures::encode(&plain_encoder, &ep.frames, &dev.plain, 8)?;
            let tokens = tokenizer.encode(&ep.meta.instruction)?;
            let demo = Demo::expert(
                &ep.meta.id,
                tokens,
                &ep.meta.poses,
                ep.meta.target.position,
                features,
                &sample_cfg,
            )?;
            if demo.id != spec.id {
                return Err(TrainError::DemoOrder {
                    demo: demo.id,
                    episode: spec.id.clone(),
                });
            }
            demo.save(&feat_dir.join(&demo.id), &encoder_id)?;
            demos.push(demo);
            obs.advance(None);
        }
        obs.task_done();
        let holdout = demos.split_off(config.episodes);
        let (specs, holdout_specs) = (
            specs[..config.episodes].to_vec(),
            specs[config.episodes..].to_vec(),
        );
        timings.push(("features".into(), clock.elapsed().as_secs_f64()));
        obs.note(&format!(
            "features cached in {:.1} s",
            clock.elapsed().as_secs_f64()
        ));
        Ok(Prepared {
            tokenizer,
            encoder,
            encoder_id,
            demos,
            specs,
            holdout,
            holdout_specs,
            timings,
        })
    }
}
