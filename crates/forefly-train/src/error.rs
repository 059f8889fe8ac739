//! The crate's one error type.

use std::path::PathBuf;

/// Everything that can go wrong preparing data for or running training.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A feature cache is malformed or does not match the encoder.
    #[error("{path}: feature cache: {reason}")]
    Cache {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A stage was given no sample.
    #[error("the training set has no sample")]
    EmptyTrainSet,
    /// The loss became NaN or infinite; the step was not applied.
    #[error("step {step}: the loss is not finite (terms: {terms:?}); stopped before applying it")]
    NonFiniteLoss {
        /// Step index within the stage.
        step: usize,
        /// Each term's value at that step.
        terms: Vec<(String, f64)>,
    },
    /// Two parts of an episode disagree in length.
    #[error("episode {episode}: {got} {what}, expected {expected}")]
    Mismatch {
        /// Episode id.
        episode: String,
        /// What was counted.
        what: &'static str,
        /// Expected count.
        expected: usize,
        /// Found count.
        got: usize,
    },
    /// A training checkpoint is missing, malformed or does not match.
    #[error("{path}: checkpoint: {reason}")]
    Checkpoint {
        /// The file or folder.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// The data crate refused something.
    #[error(transparent)]
    Data(#[from] forefly_data::DataError),
    /// The simulator refused something.
    #[error(transparent)]
    Sim(#[from] forefly_sim::SimError),
    /// The model crate refused something.
    #[error(transparent)]
    Model(#[from] forefly_model::ModelError),
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, TrainError>;
