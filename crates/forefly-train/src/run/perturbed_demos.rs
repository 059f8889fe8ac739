//! The perturbed demonstrations of a run (DART, [`crate::data::perturbed`]):
//! the expert's flights of the first training episodes with a drifting yaw,
//! flown beside the pixel detector's training where `ψ` is pretrained anew
//! ([`Run::pretrain_beside`]), encoded on two workers and cached beside the
//! other features.

use burn::module::Module;
use forefly_data::SampleConfig;
use forefly_model::ForeFlyConfig;
use forefly_sim::EpisodeSpec;

use crate::data::demo::Demo;
use crate::data::perturbed::{
    PERTURB_CORRELATION, PerturbConfig, PerturbedFlight, perturbed_flight, perturbed_id,
};
use crate::data::striped::{striped_map, striped_on_pools};
use crate::error::Result;
use crate::run::base::Run;
use crate::run::cache::FEATURES_DIR;
use crate::run::prepare::Prepared;

impl Run<'_> {
    /// The perturbed demonstrations of the first
    /// [`crate::RunConfig::perturbed_episodes`] training episodes (none for
    /// data the built-in world cannot fly), read from the feature cache
    /// where an earlier run left them.
    pub(crate) fn perturbed(
        &self,
        model: &ForeFlyConfig,
        prep: &Prepared,
        flown: Option<Vec<Option<PerturbedFlight>>>,
    ) -> Result<Vec<Demo>> {
        let (config, obs) = (self.config, self.observer);
        let n = config.perturbed_episodes.min(prep.specs.len());
        if n == 0 || !prep.in_world() {
            return Ok(Vec::new());
        }
        let specs = &prep.specs[..n];
        let feat_dir = self.out.join(FEATURES_DIR);
        let ids: Vec<String> = specs.iter().map(perturbed_id).collect();
        let cached: Vec<&String> = ids
            .iter()
            .filter(|id| feat_dir.join(format!("{id}.json")).is_file())
            .collect();
        let d = model.llm.d_model;
        // Flights flown during this run's pretraining are encoded by its new
        // encoder: no cache of an earlier one is read.
        if flown.is_none() && cached.len() == ids.len() {
            let read: Result<Vec<Demo>> = ids
                .iter()
                .map(|id| {
                    Demo::load(
                        &feat_dir.join(id),
                        &prep.encoder_id,
                        d,
                        &SampleConfig::default(),
                    )
                })
                .collect();
            match read {
                Ok(demos) => return Ok(demos),
                // Never reused damaged: flown and encoded again below.
                Err(e) => obs.note(&format!(
                    "the perturbed flights' cache is damaged ({e}): rebuilding it"
                )),
            }
        }
        let flights = match flown {
            Some(flights) => flights,
            None => {
                obs.task("perturbed flights", n, 0);
                let flights = self.fly_perturbed(specs, model.visual.image_size, config.threads);
                obs.task_done();
                flights?
            }
        };
        let plain = prep.encoder.valid();
        obs.task("encode the perturbed flights", flights.len(), 0);
        let encoded = striped_on_pools(&flights, "the perturbed flights' features", |flight| {
            let demo = flight
                .as_ref()
                .map(|f| f.demo(&prep.tokenizer, &plain, &self.devices.plain))
                .transpose()?;
            obs.advance(None);
            Ok(demo)
        });
        obs.task_done();
        let mut demos = Vec::with_capacity(n);
        for demo in encoded?.into_iter().flatten() {
            demo.save(&feat_dir.join(&demo.id), &prep.encoder_id)?;
            demos.push(demo);
        }
        obs.note(&format!(
            "{} perturbed demonstrations ({} states, yaw noise {} deg)",
            demos.len(),
            demos.iter().map(|d| d.samples.len()).sum::<usize>(),
            config.perturb_deg
        ));
        Ok(demos)
    }

    /// The expert's perturbed flights of `specs` (views of `size` pixels)
    /// on `threads` workers, one unit of the observer's task each.
    pub(crate) fn fly_perturbed(
        &self,
        specs: &[EpisodeSpec],
        size: usize,
        threads: usize,
    ) -> Result<Vec<Option<PerturbedFlight>>> {
        let config = self.config;
        let cfg = PerturbConfig {
            sigma_deg: config.perturb_deg,
            correlation: PERTURB_CORRELATION,
            max_deviation_m: config.dagger_max_deviation_m,
            seed: config.seed,
        };
        striped_map(
            specs,
            threads,
            "perturbed flights",
            || (),
            |(), spec| {
                let flight = perturbed_flight(spec, size, &cfg)?;
                self.observer.advance(None);
                Ok(flight)
            },
        )
    }
}
