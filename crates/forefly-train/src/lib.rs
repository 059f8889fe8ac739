//! Training and evaluating ForeFly (Sec. 3.4 and appendix A), as a library:
//! [`train_and_evaluate`] runs the whole pipeline of `cargo xtask train`
//! (expert demonstrations, `ψ` pretrained on the world's free labels and
//! frozen, every frame's features cached, stage 1 with the MLP head, stage 2
//! with FGAR, DAgger rounds, closed-loop evaluation beside the baselines)
//! from a plain [`RunConfig`], telling an [`Observer`] how it goes.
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

mod agent;
mod average;
mod baseline;
mod batch;
mod bearing;
mod checkpoint;
mod dagger;
mod demo;
mod demonstrations;
mod devices;
mod error;
mod evaluate;
mod features;
mod guidance;
mod observer;
mod open_loop;
mod parallel;
mod perturbed;
mod phase;
mod pipeline;
mod prepare;
mod pretrain;
mod recorded;
mod run;
mod run_config;
mod run_log;
mod schedule;
mod stage;
mod striped;

pub use agent::{FlightConfig, FlightTimes, Rollout, corrected_demo, fly, fly_timed};
pub use average::WeightAverage;
pub use baseline::Baseline;
pub use batch::{BatchShape, EpisodeView, TrainBatch, make_batch};
pub use bearing::BearingPolicy;
pub use checkpoint::{
    LATEST_FILE, Progress, Resumed, latest_checkpoint, load_train_checkpoint, read_progress,
    save_train_checkpoint,
};
pub use demo::Demo;
pub use demonstrations::{DemonstrationSet, demonstration, render_demonstrations, write_dataset};
pub use devices::Devices;
pub use error::{Result, TrainError};
pub use evaluate::{
    EvalSet, PolicyReport, evaluate_baseline, evaluate_model, report, write_policy_episodes,
};
pub use features::{EpisodeFeatures, FEATURES_KEY};
pub use guidance::{
    GUIDANCE_DIMS, GUIDANCE_SCALE_M, GUIDANCE_Z_SCALE_M, GuidanceConfig, guidance, start_bearing,
};
pub use observer::{Flow, Observer, Silent};
pub use open_loop::{DETOUR_DEG, DETOUR_FROM_M, OpenLoop, TURN_DEG, open_loop};
pub use parallel::{ParallelGrads, parallel_grads, replica, replica_on, thread_pools};
pub use phase::{Phase, UnknownPhase};
pub use pipeline::{CHECKPOINTS_DIR, LAST_DIR, MODEL_DIR, NO_DAGGER_DIR, Run};
pub use prepare::{ENCODER_FILE, FEATURES_DIR, Prepared};
pub use pretrain::{PretrainConfig, PretrainLog, pretrain_encoder};
pub use recorded::{DATA_FILE, DataPlan, DataRecord, PRETRAIN_MAX_EPISODES, evaluate_recorded};
pub use run::{LOG_FILE, RESULTS_FILE, RunOutcome, train_and_evaluate};
pub use run_config::RunConfig;
pub use run_log::RunLog;
pub use schedule::Schedule;
pub use stage::{Stage, StageConfig, StepLog, TrainSet, run_stage};
