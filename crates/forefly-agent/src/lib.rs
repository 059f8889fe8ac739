//! The ForeFly policy as something you fly: a trained checkpoint (or a
//! baseline) closed loop in the built-in world, without the optimizer, run
//! folders or DAgger of `forefly-train`.
//!
//! - The input contract that training and flying share, so they cannot
//!   drift apart: `ψ`'s features of every frame ([`EpisodeFeatures`]), the
//!   TravelUAV navigation aids of the guidance token ([`guidance`]) and the
//!   clearance its depth views measure ([`ClearanceSensor`]), and the
//!   model's batch of a set of states ([`make_batch`], shaped by
//!   [`BatchShape`], reading no frame after `t`).
//! - Closed-loop flight ([`fly`], [`fly_timed`]): many episodes in lockstep,
//!   one batched forward per step, the online dual memory of Algorithm 1
//!   updated as the drone moves; the visited states come back
//!   ([`Rollout`]).
//! - Baselines ([`Baseline`]: random, fixed, [`BearingPolicy`], expert) and
//!   evaluation under TravelUAV's protocol ([`EvalSet`], [`evaluate_model`],
//!   [`evaluate_baseline`], [`write_policy_episodes`]), progress through a
//!   callback.
//!
//! Loading a checkpoint and flying it on a few episodes (here the
//! checkpoint is a freshly initialised tiny network, saved first):
//!
//! ```
//! use forefly_agent::{EvalSet, evaluate_model, report};
//! use forefly_metrics::Protocol;
//! use forefly_model::{DeviceChoice, ForeFlyConfig, InstructionTokenizer};
//!
//! let device = DeviceChoice::Flex.device()?;
//! # let dir = tempfile::tempdir()?;
//! # let checkpoint = dir.path().join("model");
//! # let config = ForeFlyConfig::tiny().with_guidance_dims(forefly_agent::GUIDANCE_DIMS);
//! # forefly_model::save_checkpoint(&checkpoint, &config, &config.init(&device)?)?;
//! // `checkpoint`: a folder of `cargo xtask train` (runs/train-tiny-s0/model).
//! let (_config, model) = forefly_model::load_checkpoint(&checkpoint, &device)?;
//! let tokenizer = InstructionTokenizer::builtin()?;
//! let specs = EvalSet::all(1).specs()?; // one episode per split
//! let mut done = 0;
//! let episodes = evaluate_model(&model, &tokenizer, &specs, &device, |_| done += 1)?;
//! assert_eq!((episodes.len(), done), (3, 3));
//! println!("{}", report(&episodes, Protocol::default())?.to_json());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod baseline;
mod batch;
mod bearing;
mod clearance;
mod encode;
mod error;
mod evaluate;
mod features;
mod features_file;
mod flight;
mod guidance;
mod inputs;
mod pools;
mod reflex;
mod running;
mod sweep;

pub use baseline::Baseline;
pub use batch::{BatchShape, EpisodeView, TargetPhrase, TrainBatch, make_batch};
pub use bearing::BearingPolicy;
pub use clearance::{
    CLEARANCE_DIMS, CLEARANCE_HEADINGS, CLEARANCE_REACH_M, CLEARANCE_VALUES, ClearanceSensor,
    clearance_in_frame,
};
pub use encode::image_pixels;
pub use error::{AgentError, Result};
pub use evaluate::{
    BASELINE_THREADS, EvalSet, PolicyReport, evaluate_baseline, evaluate_model,
    evaluate_model_with, evaluate_part, flight_parts, report, write_policy_episodes,
};
pub use features::EpisodeFeatures;
pub use features_file::FEATURES_KEY;
pub use flight::{FlightConfig, FlightTimes, Rollout, fly, fly_timed, pose_records};
pub use guidance::{
    GUIDANCE_DIMS, GUIDANCE_SCALE_M, GUIDANCE_Z_SCALE_M, GuidanceConfig, LandingNotice, guidance,
    rotate_yaw, start_bearing,
};
pub use inputs::{Inputs, Instructions, SHUFFLE_SEED, Views, shuffle_instructions};
pub use pools::{scoped_parts, thread_pools};
pub use reflex::{DepthReflex, FLOOR_M, Reflex, ReflexConfig};

/// The example of `README.md`, compiled as a doctest.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;
