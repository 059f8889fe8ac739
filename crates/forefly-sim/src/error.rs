//! The crate's one error type.

use std::path::PathBuf;

/// Everything that can go wrong in the built-in world.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A configuration field is outside its domain.
    #[error("invalid sim config: {field} = {value}: {reason}")]
    InvalidConfig {
        /// Field name.
        field: &'static str,
        /// The value given, formatted.
        value: String,
        /// What the field must satisfy.
        reason: &'static str,
    },
    /// An action holds a NaN or infinite number.
    #[error("step {step}: action has a non-finite {field} ({value})")]
    NonFiniteAction {
        /// Step index of the episode.
        step: usize,
        /// `direction` or `magnitude`.
        field: &'static str,
        /// The value found.
        value: f64,
    },
    /// `step` was called before `reset` or after the episode ended.
    #[error("no episode is running (call reset first; the last one ended at step {last_step:?})")]
    NotRunning {
        /// The step at which the last episode ended, if any.
        last_step: Option<usize>,
    },
    /// The planner found no collision-free route.
    #[error(
        "map {map_seed}: no collision-free route from ({from_x:.1}, {from_y:.1}) to ({to_x:.1}, {to_y:.1})"
    )]
    NoRoute {
        /// Map seed.
        map_seed: u64,
        /// Start x, metres.
        from_x: f64,
        /// Start y, metres.
        from_y: f64,
        /// Goal x, metres.
        to_x: f64,
        /// Goal y, metres.
        to_y: f64,
    },
    /// An episode position past the end of its stream.
    #[error(
        "episode {k} of the {split} {purpose} stream is out of range: a stream holds positions below {limit} (past them it would reach another stream's episodes)"
    )]
    EpisodeOutOfRange {
        /// Split name.
        split: String,
        /// `train` or `eval`.
        purpose: &'static str,
        /// The requested position.
        k: usize,
        /// The positions a stream holds.
        limit: usize,
    },
    /// Training episodes of a split that has none: `unseen_map` and
    /// `unseen_object` are evaluation splits only.
    #[error(
        "the {split} split has no training episodes: it is held out for evaluation (training demonstrations come from the seen split)"
    )]
    NoTrainingStream {
        /// Split name.
        split: String,
    },
    /// No episode with the requested properties could be sampled.
    #[error("map {map_seed}: could not sample an episode for split {split} after {tries} tries")]
    NoEpisode {
        /// Map seed.
        map_seed: u64,
        /// Split name.
        split: String,
        /// Attempts made.
        tries: usize,
    },
    /// Writing an image failed.
    #[error("writing {path}: {message}")]
    Image {
        /// Destination.
        path: PathBuf,
        /// What failed.
        message: String,
    },
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, SimError>;
