//! The crate's one error type: every variant names the file, and the field
//! and index where there is one.

use std::path::PathBuf;

/// Everything that can go wrong reading or writing episodes.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    /// A file or folder could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A required file is missing.
    #[error("{path}: missing")]
    Missing {
        /// The file or folder.
        path: PathBuf,
    },
    /// A JSON file does not parse.
    #[error("{path}: invalid JSON: {message}")]
    Json {
        /// The file.
        path: PathBuf,
        /// The parser's message (with line and column).
        message: String,
    },
    /// A field is missing or malformed.
    #[error("{path}: field `{field}`: {reason}")]
    Field {
        /// The file.
        path: PathBuf,
        /// Field path, e.g. `poses[3].position[1]`.
        field: String,
        /// What is wrong.
        reason: String,
    },
    /// A trajectory has no state.
    #[error("{path}: empty trajectory in `{field}`")]
    EmptyTrajectory {
        /// The file.
        path: PathBuf,
        /// The field holding it.
        field: String,
    },
    /// A split name is not one of the three.
    #[error("{path}: unknown split {value:?} (expected seen, unseen_map or unseen_object)")]
    UnknownSplit {
        /// The file.
        path: PathBuf,
        /// The value found.
        value: String,
    },
    /// A tensor has the wrong shape, dtype or is absent.
    #[error("{path}: tensor `{tensor}`: {reason}")]
    Tensor {
        /// The file.
        path: PathBuf,
        /// Tensor name.
        tensor: String,
        /// What is wrong.
        reason: String,
    },
    /// An image does not decode or has the wrong size.
    #[error("{path}: image: {reason}")]
    Image {
        /// The image file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A view folder holds a different number of images than the trajectory has states.
    #[error("{path}: {got} images for {expected} states")]
    FrameCount {
        /// The folder.
        path: PathBuf,
        /// States in the trajectory.
        expected: usize,
        /// Images found.
        got: usize,
    },
    /// A dataset folder is of no known layout, or inconsistent.
    #[error("{path}: {reason}")]
    Layout {
        /// The folder.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// Building samples failed in the anchor tracker or memory.
    #[error("episode {episode}: {source}")]
    Memory {
        /// Episode id.
        episode: String,
        /// The cause.
        source: forefly_memory::MemoryError,
    },
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, DataError>;

pub(crate) fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> DataError {
    let path = path.into();
    move |source| {
        if source.kind() == std::io::ErrorKind::NotFound {
            DataError::Missing { path }
        } else {
            DataError::Io { path, source }
        }
    }
}

/// The error of creating the folder `path` (never [`DataError::Missing`]:
/// the folder is what was to be made, e.g. under a read-only `/proc`).
pub(crate) fn create(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> DataError {
    let path = path.into();
    move |e| DataError::Io {
        path,
        source: std::io::Error::new(e.kind(), format!("cannot create this folder: {e}")),
    }
}

pub(crate) fn field(
    path: &std::path::Path,
    field: impl Into<String>,
    reason: impl Into<String>,
) -> DataError {
    DataError::Field {
        path: path.to_path_buf(),
        field: field.into(),
        reason: reason.into(),
    }
}
