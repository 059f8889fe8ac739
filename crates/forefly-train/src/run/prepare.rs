//! What every training phase (and every ablation variant) of a run shares:
//! the expert demonstrations, `ψ` pretrained on their free labels and
//! frozen, and every frame's features, cached in the run folder (Sec. 3.4:
//! the frozen encoder's features are computed once). The demonstrations are
//! rendered from the built-in world, or read from a dataset folder
//! ([`crate::RunConfig::data`], [`crate::data::recorded`](crate::DataRecord)).

use std::path::Path;
use std::time::Instant;

use burn::module::Module;
use forefly_data::{Dataset, EpisodeData, Frames};
use forefly_model::{ForeFlyConfig, InstructionTokenizer, VisualEncoder};
use forefly_sim::{EpisodeSpec, PlannerConfig, Purpose, WorldCache};

use crate::data::demo::Demo;
use crate::data::demonstrations::{DemonstrationSet, render_demonstrations};
use crate::data::perturbed::PerturbedFlight;
use crate::data::recorded::{
    DataPlan, DataRecord, PRETRAIN_MAX_EPISODES, matches_world, world_specs,
};
use crate::data::striped::striped_on_pools;
use crate::error::{Result, TrainError};
use crate::fit::presence::held_out_scores;
use crate::observer::stop_point;
use crate::run::base::Run;
use crate::run::run_log::RunLog;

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
    /// Their episodes in the built-in world (empty for recorded data that
    /// is not the world's: TravelUAV).
    pub specs: Vec<EpisodeSpec>,
    /// Held-out demonstrations of the training split (the episodes after
    /// `demos` in the same stream, or a dataset's last ones), never trained on.
    pub holdout: Vec<Demo>,
    /// Their episodes in the built-in world (as `specs`).
    pub holdout_specs: Vec<EpisodeSpec>,
    /// The expert's flights of the first training episodes with noise
    /// injected, labelled with its clean actions
    /// ([`crate::RunConfig::perturbed_episodes`], DART; trained on beside
    /// `demos`).
    pub perturbed: Vec<Demo>,
    /// What the run read from a dataset folder (`None`: rendered from the
    /// built-in world).
    pub recorded: Option<DataRecord>,
    /// Seconds per step taken (`data`, `pretrain`, `features`, or `cache`).
    pub timings: Vec<(String, f64)>,
}

impl Prepared {
    /// Whether every demonstration is an episode of the built-in world that
    /// can be flown again (DAgger, the held-out closed loop).
    pub fn in_world(&self) -> bool {
        self.specs.len() == self.demos.len() && self.holdout_specs.len() == self.holdout.len()
    }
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
        let (mut prep, flown) = match &self.config.data {
            None => self.prepare_world(model, log)?,
            Some(dir) => (self.prepare_recorded(model, log, dir)?, None),
        };
        let clock = Instant::now();
        prep.perturbed = self.perturbed(model, &prep, flown)?;
        if !prep.perturbed.is_empty() {
            prep.timings
                .push(("perturbed".into(), clock.elapsed().as_secs_f64()));
        }
        Ok(prep)
    }

    /// The demonstrations, pretrained encoder and features of the built-in
    /// world, and the perturbed flights where they were flown beside the
    /// detector's training (`None`: the cache was read, or none are asked).
    fn prepare_world(
        &self,
        model: &ForeFlyConfig,
        log: &mut RunLog,
    ) -> Result<(Prepared, Option<Vec<Option<PerturbedFlight>>>)> {
        let (config, obs) = (self.config, self.observer);
        let mut timings = Vec::new();
        let tokenizer = InstructionTokenizer::builtin()?;
        let clock = Instant::now();
        let mut specs = self.training_specs()?;
        let ids: Vec<&str> = specs.iter().map(|s| s.id.as_str()).collect();
        let (encoder, encoder_id, mut demos, flown) = match self.cached(model, &ids)? {
            Some(c) => {
                timings.push(("cache".into(), clock.elapsed().as_secs_f64()));
                (c.encoder, c.encoder_id, c.demos, None)
            }
            None => {
                let size = model.visual.image_size;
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
                // Pretraining sees the training demonstrations only.
                let frames: Vec<&Frames> = episodes[..config.episodes]
                    .iter()
                    .take(PRETRAIN_MAX_EPISODES)
                    .map(|e| &e.frames)
                    .collect();
                // The perturbed flights need no network: flown on ψ's core
                // once ψ is trained, beside the detector's training (on
                // every core without a detector).
                let n_perturbed = config.perturbed_episodes.min(config.episodes);
                let perturb_specs = &specs[..n_perturbed];
                let threads = if model.visual.detector.is_some() {
                    1
                } else {
                    config.threads
                };
                let (encoder, encoder_id, flown) = self.pretrain_beside(
                    model,
                    &frames,
                    log,
                    (n_perturbed, || {
                        (n_perturbed > 0)
                            .then(|| self.fly_perturbed(perturb_specs, size, threads))
                            .transpose()
                    }),
                )?;
                timings.push(("pretrain".into(), clock.elapsed().as_secs_f64()));
                let clock = Instant::now();
                obs.task("encode ψ", episodes.len(), 0);
                let plain = encoder.valid();
                // The presence head on the held-out demonstrations' down views.
                let held: Vec<&Frames> = episodes[config.episodes..]
                    .iter()
                    .map(|e| &e.frames)
                    .collect();
                self.score_held_out(&plain, &held, log)?;
                // Two workers, each on a rayon pool of its own (a demonstration's
                // features do not depend on which encodes it).
                let jobs: Vec<(&EpisodeData, &EpisodeSpec)> = episodes.iter().zip(&specs).collect();
                let demos = striped_on_pools(&jobs, "the feature cache", |&(ep, spec)| {
                    let demo = self.encode_demo(ep, (&plain, &tokenizer, &encoder_id))?;
                    if demo.id != spec.id {
                        return Err(TrainError::DemoOrder {
                            demo: demo.id,
                            episode: spec.id.clone(),
                        });
                    }
                    obs.advance(None);
                    stop_point(obs, "the feature cache")?;
                    Ok(demo)
                });
                obs.task_done();
                let demos = demos?;
                timings.push(("features".into(), clock.elapsed().as_secs_f64()));
                obs.note(&format!(
                    "features cached in {:.1} s",
                    clock.elapsed().as_secs_f64()
                ));
                (encoder, encoder_id, demos, flown)
            }
        };
        let holdout = demos.split_off(config.episodes);
        let holdout_specs = specs.split_off(config.episodes);
        let prepared = Prepared {
            tokenizer,
            encoder,
            encoder_id,
            demos,
            specs,
            holdout,
            holdout_specs,
            perturbed: Vec::new(),
            recorded: None,
            timings,
        };
        Ok((prepared, flown))
    }

    /// The encoder's presence head and pixel detector (where it has them)
    /// on the held-out demonstrations' down views, noted and logged.
    fn score_held_out(
        &self,
        plain: &VisualEncoder,
        held: &[&Frames],
        log: &mut RunLog,
    ) -> Result<()> {
        for (note, line) in held_out_scores(plain, held, &self.devices.plain)? {
            self.observer.note(&note);
            log.write(&line)?;
        }
        Ok(())
    }

    fn prepare_recorded(
        &self,
        model: &ForeFlyConfig,
        log: &mut RunLog,
        dir: &Path,
    ) -> Result<Prepared> {
        let (config, obs) = (self.config, self.observer);
        let mut timings = Vec::new();
        let tokenizer = InstructionTokenizer::builtin()?;
        let clock = Instant::now();
        let dataset = Dataset::open(dir)?;
        if dataset.layout() == forefly_data::DatasetLayout::Episodes
            && let Some((id, split)) = crate::data::recorded::first_evaluation_episode(
                dataset.entries().iter().map(|e| e.id.as_str()),
            )
        {
            return Err(TrainError::EvaluationEpisode {
                dir: dir.to_path_buf(),
                episode: id.to_owned(),
                split: split.to_string(),
            });
        }
        let plan = DataPlan::new(dataset.len(), config.episodes, config.holdout_episodes);
        let order: Vec<usize> = plan.train.iter().chain(&plan.holdout).copied().collect();
        let entries = dataset.entries();
        let ids: Vec<&str> = order.iter().map(|&i| entries[i].id.as_str()).collect();
        let id_list =
            |idx: &[usize]| -> Vec<String> { idx.iter().map(|&i| entries[i].id.clone()).collect() };
        // Episodes of this version of the built-in world can be flown again.
        let mut specs = if crate::data::recorded::flies_in_world(dataset.layout()) {
            world_specs(&ids)
        } else {
            None
        };
        let unused = dataset.len() - order.len();
        obs.note(&format!(
            "{}: {} episodes ({} layout): {} trained on, {} held out{}",
            dir.display(),
            dataset.len(),
            dataset.layout(),
            plan.train.len(),
            plan.holdout.len(),
            if unused > 0 {
                format!(", {unused} unused")
            } else {
                String::new()
            }
        ));
        let (encoder, encoder_id, mut demos, pretrained_on) = match self.cached(model, &ids)? {
            Some(c) => {
                timings.push(("cache".into(), clock.elapsed().as_secs_f64()));
                // The poses were compared when the cache was written.
                let before = DataRecord::load(self.out)?;
                if !before.as_ref().is_some_and(|r| r.in_world) {
                    specs = None;
                }
                let on = before
                    .map(|r| r.encoder_pretrained_on)
                    .unwrap_or_else(|| "unknown (cache)".into());
                (c.encoder, c.encoder_id, c.demos, on)
            }
            None => {
                // The first training episodes, for pretraining (and encoded
                // from memory after it); every other one is read when encoded.
                let size = model.visual.image_size;
                let first = plan.train.len().min(PRETRAIN_MAX_EPISODES);
                let mut head = Vec::with_capacity(first);
                obs.task("read", first, 0);
                for &i in &plan.train[..first] {
                    let ep = dataset.read(i)?;
                    let frames = ep.frames.resized(size).ok_or(TrainError::FrameSize {
                        width: ep.frames.width,
                        height: ep.frames.height,
                        expected: size,
                    })?;
                    head.push(EpisodeData {
                        meta: ep.meta,
                        frames,
                    });
                    obs.advance(None);
                }
                obs.task_done();
                timings.push(("data".into(), clock.elapsed().as_secs_f64()));
                let clock = Instant::now();
                let labelled = head
                    .iter()
                    .all(|e| e.frames.semantic.is_some() && e.frames.depth.is_some());
                let (encoder, encoder_id, on) = if labelled {
                    let frames: Vec<&Frames> = head.iter().map(|e| &e.frames).collect();
                    let (e, id) = self.pretrain(model, &frames, log)?;
                    (e, id, "dataset".to_owned())
                } else {
                    obs.note(&format!(
                        "the dataset records no semantic labels (or no depth): ψ is pretrained on {first} demonstrations of the built-in world instead"
                    ));
                    let set = DemonstrationSet::training(first, size, config.threads);
                    let world = render_demonstrations(&set, obs, |_, ep| Ok(ep.frames))?;
                    let frames: Vec<&Frames> = world.iter().collect();
                    let (e, id) = self.pretrain(model, &frames, log)?;
                    (e, id, "built-in world".to_owned())
                };
                timings.push(("pretrain".into(), clock.elapsed().as_secs_f64()));
                let clock = Instant::now();
                obs.task("encode ψ", order.len(), 0);
                let plain = encoder.valid();
                let mut demos = Vec::with_capacity(order.len());
                let mut held = Vec::with_capacity(plan.holdout.len());
                let mut head = head.into_iter();
                for (k, &i) in order.iter().enumerate() {
                    let ep = match head.next() {
                        Some(ep) => ep,
                        None => dataset.read(i)?,
                    };
                    if let Some(s) = &specs
                        && !matches_world(&ep, &s[k])
                    {
                        obs.note(&format!(
                            "{}: the poses differ from the built-in world's episode of that id (another version of the world): no DAgger or held-out closed loop",
                            ep.meta.id
                        ));
                        specs = None;
                    }
                    demos.push(self.encode_demo(&ep, (&plain, &tokenizer, &encoder_id))?);
                    if k >= plan.train.len() {
                        held.push(ep.frames);
                    }
                    obs.advance(None);
                    stop_point(obs, "the feature cache")?;
                }
                obs.task_done();
                let held: Vec<&Frames> = held.iter().collect();
                self.score_held_out(&plain, &held, log)?;
                timings.push(("features".into(), clock.elapsed().as_secs_f64()));
                (encoder, encoder_id, demos, on)
            }
        };
        let record = DataRecord {
            dir: dir.to_path_buf(),
            layout: dataset.layout().to_string(),
            train: id_list(&plan.train),
            holdout: id_list(&plan.holdout),
            unused,
            encoder_pretrained_on: pretrained_on,
            in_world: specs.is_some(),
        };
        record.save(self.out)?;
        let holdout = demos.split_off(plan.train.len());
        let (specs, holdout_specs) = match specs {
            Some(mut s) => {
                let h = s.split_off(plan.train.len());
                (s, h)
            }
            None => (Vec::new(), Vec::new()),
        };
        Ok(Prepared {
            tokenizer,
            encoder,
            encoder_id,
            demos,
            specs,
            holdout,
            holdout_specs,
            perturbed: Vec::new(),
            recorded: Some(record),
            timings,
        })
    }
}
