//! A built-in procedural 3D aerial world for ForeFly.
//!
//! TravelUAV's Unreal/AirSim simulator needs a GPU, 483 GB of data and a
//! launch procedure its users struggle with; this crate replaces it with a
//! procedural city (`City`) that renders the five views by ray casting on a CPU
//! and runs closed-loop episodes in seconds, deterministic from a seed.
//!
//! The geometry is parry3d's f64 build (the nalgebra line), so positions stay
//! `Point3<f64>` in metres, as in the rest of the workspace.

mod camera;
mod city;
mod distractors;
mod env;
mod episode;
mod error;
mod image;
mod instruction;
mod kinematics;
mod planner;
mod policy;
mod rng;
mod scene;
mod semantic;
mod world_cache;

pub use camera::{CameraConfig, Renderer, View};
pub use city::{City, CityConfig, Landmark, Layout, Object, Solid};
pub use distractors::{
    DISTRACTOR_MAX_M, DISTRACTOR_MIN_M, ON_THE_WAY_M, PER_LANDMARK, UNIQUE_WITHIN_M, confusable,
    in_distractor_ring, on_the_way, targetable,
};
pub use env::{Env, EnvConfig, Observation, SimEnv, StepInfo, Transition};
pub use episode::{
    EPISODES_PER_STREAM, EpisodeSpec, Purpose, SEEN_EVAL_OFFSET, SEEN_MAP_SEEDS, START_ALTITUDE_M,
    TargetSpec, UNSEEN_MAP_SEEDS, World, city_config, episode_id, episode_slot, find_episode,
    parse_episode_id, sample_episode, target_classes,
};
pub use error::{Result, SimError};
pub use image::{ViewImage, write_rgb_png};
pub use instruction::instruction;
pub use kinematics::{Action, HEADING_MIN_MOTION_M, Pose, UavConfig, heading_after};
pub use planner::{Expert, Occupancy, PlannerConfig, resample};
pub use policy::{ExpertPolicy, FixedPolicy, Policy, RandomPolicy, rollout};
pub use rng::Rng;
pub use scene::{Hit, Scene};
pub use semantic::{HELD_OUT_TARGETS, NamedColour, PALETTE, SemanticClass, TRAIN_TARGETS};
pub use world_cache::WorldCache;
