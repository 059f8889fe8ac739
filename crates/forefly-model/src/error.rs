//! The crate's one error type.

use std::path::{Path, PathBuf};

/// Everything that can go wrong building, loading or running a model.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// A preset name is not one of [`crate::Preset::ALL`].
    #[error("unknown preset {name:?}: expected tiny, small or paper")]
    UnknownPreset {
        /// The name given.
        name: String,
    },
    /// A file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A JSON file does not parse.
    #[error("{path}: invalid JSON: {message}")]
    Json {
        /// The file.
        path: PathBuf,
        /// The parser's message.
        message: String,
    },
    /// A field of a config file is missing or out of its domain.
    #[error("{path}: field `{field}`: {reason}")]
    ConfigField {
        /// The file.
        path: PathBuf,
        /// Field name.
        field: String,
        /// What is wrong.
        reason: String,
    },
    /// A configuration validated in memory (built in code, or not yet tied
    /// to a file) has a field out of its domain; see [`ModelError::in_file`].
    #[error("invalid config: {field}: {reason}")]
    InvalidConfig {
        /// Field name.
        field: String,
        /// What is wrong.
        reason: String,
    },
    /// A safetensors file is malformed (truncated, hostile header, ...).
    #[error("{path}: not a valid safetensors file: {message}")]
    Safetensors {
        /// The file.
        path: PathBuf,
        /// The parser's message.
        message: String,
    },
    /// A weight the architecture needs is absent.
    #[error("weight `{key}` is missing (looked in {path})")]
    MissingWeight {
        /// Checkpoint key.
        key: String,
        /// The file or index searched.
        path: PathBuf,
    },
    /// A weight has the wrong shape.
    #[error("{path}: weight `{key}` has shape {got:?}, expected {expected:?}")]
    WeightShape {
        /// The file.
        path: PathBuf,
        /// Checkpoint key.
        key: String,
        /// Shape the architecture needs.
        expected: Vec<usize>,
        /// Shape found.
        got: Vec<usize>,
    },
    /// A weight has a dtype this loader does not read.
    #[error("{path}: weight `{key}` has dtype {dtype}, expected {expected}")]
    WeightDtype {
        /// The file.
        path: PathBuf,
        /// Checkpoint key.
        key: String,
        /// The dtype found.
        dtype: String,
        /// What the reader accepts.
        expected: String,
    },
    /// A weight holds NaN or an infinity (the model's outputs would be too).
    #[error("{path}: weight `{key}` holds a non-finite value ({value}) at flat index {index}")]
    NonFiniteWeight {
        /// The file.
        path: PathBuf,
        /// Checkpoint key.
        key: String,
        /// Flat index of the first non-finite value.
        index: usize,
        /// The value.
        value: f32,
    },
    /// A checkpoint holds a weight the model does not have (another config).
    #[error("{path}: weight `{key}` is not part of this model (a checkpoint of another config?)")]
    UnexpectedWeight {
        /// Checkpoint key.
        key: String,
        /// The file.
        path: PathBuf,
    },
    /// A `tokenizer.json` does not parse, lacks `<pad>`, or cannot encode.
    #[error("{path}: tokenizer: {message}")]
    Tokenizer {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A token id is outside the vocabulary.
    #[error("token {index}: id {id} is outside the vocabulary of {vocab}")]
    TokenOutOfRange {
        /// Position in the input.
        index: usize,
        /// The id.
        id: i64,
        /// Vocabulary size.
        vocab: usize,
    },
    /// A sequence is longer than the model's positions.
    #[error("sequence of {len} positions exceeds the model's maximum of {max}")]
    SequenceTooLong {
        /// Length given.
        len: usize,
        /// `max_position_embeddings`.
        max: usize,
    },
    /// A configuration or file would take more memory than this process
    /// may allocate ([`forefly_metrics::memory_budget`]), or a dimension
    /// exceeds its bound (docs/limits.md); refused before allocating.
    #[error("{what}: needs about {bytes} bytes, more than {budget} bytes {bound}")]
    TooLarge {
        /// What was to be built or read (`model config`, a file, ...).
        what: String,
        /// The estimated size, bytes.
        bytes: u128,
        /// The bound it exceeds, bytes.
        budget: u128,
        /// Which bound: this machine's memory, or a fixed limit.
        bound: &'static str,
    },
    /// The requested device cannot be used here.
    #[error("device {name}: {reason}")]
    Device {
        /// `flex`, `ndarray` or `wgpu`.
        name: String,
        /// Why not.
        reason: String,
    },
}

impl ModelError {
    /// The error of a configuration read from `path`: an
    /// [`InvalidConfig`](ModelError::InvalidConfig) becomes a
    /// [`ConfigField`](ModelError::ConfigField) naming that file, a
    /// [`TooLarge`](ModelError::TooLarge) names it in `what`; any other
    /// error is returned unchanged.
    pub fn in_file(self, path: &Path) -> Self {
        match self {
            Self::InvalidConfig { field, reason } => Self::ConfigField {
                path: path.into(),
                field,
                reason,
            },
            Self::TooLarge {
                what,
                bytes,
                budget,
                bound,
            } => Self::TooLarge {
                what: format!("{}: {what}", path.display()),
                bytes,
                budget,
                bound,
            },
            other => other,
        }
    }
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, ModelError>;
