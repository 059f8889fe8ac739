//! Training and evaluating ForeFly (Sec. 3.4 and appendix A), as a library:
//! [`train_and_evaluate`] runs the whole pipeline of `cargo xtask train`
//! (expert demonstrations, `ψ` pretrained on the world's free labels and
//! frozen, every frame's features cached, stage 1 with the MLP head, stage 2
//! with FGAR, DAgger rounds, closed-loop evaluation beside the baselines)
//! from a plain [`RunConfig`], telling an [`Observer`] how it goes.
//!
//! The crate is in three folders that import only downward: `data/`
//! (demonstrations, their perturbed flights, recorded datasets, DAgger's
//! relabelling, the rare-state classifiers) -> `fit/` (the stage loop,
//! schedule, weight average, parallel gradients, checkpoints, pretraining,
//! open-loop diagnostics) -> `run/` (the [`Run`] and its phases). The
//! policy you fly (features, guidance, batches, closed-loop flights,
//! baselines, evaluation) is the `forefly-agent` crate, re-exported here.
//!
//! The pieces are public for pipelines of one's own: [`Run`]'s phases,
//! [`render_demonstrations`], the feature cache ([`EpisodeFeatures`]), batches
//! with no input after `t` ([`make_batch`], shaped by [`BatchShape`]), the
//! stage loop ([`run_stage`]: AdamW, warm-up + cosine, clipping, a NaN stop),
//! resumable checkpoints, closed-loop flights ([`fly`]) and DAgger's
//! corrected states, evaluation ([`evaluate_model`], [`evaluate_baseline`])
//! and the TravelUAV navigation aids of the guidance token.
//!
//! ```no_run
//! use forefly_model::DeviceChoice;
//! use forefly_train::{Devices, RunConfig, Silent, train_and_evaluate};
//!
//! let config = RunConfig { episodes: 8, epochs: 1.0, dagger_rounds: 0, eval_episodes: 4,
//!     ..RunConfig::default() };
//! let devices = Devices::new(DeviceChoice::Flex)?;
//! let outcome = train_and_evaluate(&config, &devices, "runs/mine".as_ref(), false, &Silent)?;
//! println!("{}", forefly_metrics::policy_table(&outcome.reports.iter()
//!     .map(|(n, r)| (n.as_str(), &r.metrics)).collect::<Vec<_>>()));
//! # Ok::<(), forefly_train::TrainError>(())
//! ```

mod data;
mod error;
mod fit;
mod observer;
mod phase;
mod run;

pub use data::demo::Demo;
pub use data::demonstrations::{
    DemonstrationSet, demonstration, render_demonstrations, write_dataset,
};
pub use data::rare::{DETOUR_DEG, DETOUR_FROM_M, GLIDE_DOWN, NEAR_ABOVE_M, NEAR_M, TURN_DEG};
pub use data::recorded::{DATA_FILE, DataPlan, DataRecord, PRETRAIN_MAX_EPISODES};
pub use data::relabel::corrected_demo;
pub use error::{Result, TrainError};
pub use fit::average::WeightAverage;
pub use fit::checkpoint::{
    LATEST_FILE, Resumed, checkpoint_folders, latest_checkpoint, load_train_checkpoint,
    read_progress, save_train_checkpoint, verify_checkpoint,
};
pub use fit::detect::pretrain_detector;
pub use fit::detect_config::{DetectorConfig, DetectorLog};
pub use fit::devices::Devices;
pub use fit::open_loop::{OpenLoop, evaluate_recorded, open_loop};
pub use fit::parallel::{ParallelGrads, parallel_grads, replica, replica_on};
pub use fit::pretrain::{PretrainConfig, PretrainLog, pretrain_encoder};
pub use fit::schedule::Schedule;
pub use fit::stage::{Stage, StageConfig, StepLog, TrainSet, run_stage};
pub use forefly_agent::{
    Baseline, BatchShape, BearingPolicy, EpisodeFeatures, EpisodeView, EvalSet, FEATURES_KEY,
    FlightConfig, FlightTimes, GUIDANCE_DIMS, GUIDANCE_SCALE_M, GUIDANCE_Z_SCALE_M, GuidanceConfig,
    Inputs, Instructions, LandingNotice, PolicyReport, Reflex, Rollout, TrainBatch, Views, fly,
    fly_timed, guidance, make_batch, report, start_bearing, thread_pools, write_policy_episodes,
};
pub use observer::{Flow, Observer, Silent};
pub use phase::{Phase, Progress, UnknownPhase};
pub use run::base::{CHECKPOINTS_DIR, LAST_DIR, MODEL_DIR, NO_DAGGER_DIR, Run};
pub use run::cache::{ENCODER_FILE, FEATURES_DIR};
pub use run::evaluate::{evaluate_baseline, evaluate_model, evaluate_model_with};
pub use run::lock::{LOCK_FILE, RunLock};
pub use run::prepare::Prepared;
pub use run::run_config::RunConfig;
pub use run::run_log::RunLog;
pub use run::train::{LOG_FILE, RESULTS_FILE, RunOutcome, train_and_evaluate};
