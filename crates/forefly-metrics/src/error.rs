//! The crate's one error type.

/// Everything that can go wrong when scoring episodes.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MetricsError {
    /// A path holds no position.
    #[error("episode {episode:?}: {field} is empty")]
    EmptyPath {
        /// Episode id.
        episode: String,
        /// `gt_path` or `path`.
        field: &'static str,
    },
    /// A coordinate is NaN or infinite.
    #[error("episode {episode:?}: {field}[{index}] has a non-finite coordinate ({value})")]
    NonFinite {
        /// Episode id.
        episode: String,
        /// `gt_path`, `path` or `target`.
        field: &'static str,
        /// Position index within the field (0 for `target`).
        index: usize,
        /// The value found.
        value: f64,
    },
    /// A distance derived from finite coordinates overflows f64.
    #[error("episode {episode:?}: the {quantity} overflows (coordinates too far apart)")]
    Overflow {
        /// Episode id.
        episode: String,
        /// `gt_path length`, `path length`, `navigation error`, ...
        quantity: &'static str,
    },
    /// A protocol parameter is outside its domain.
    #[error("invalid protocol: {field} = {value}: {reason}")]
    InvalidProtocol {
        /// Field name, as in [`crate::Protocol`].
        field: &'static str,
        /// The value given.
        value: f64,
        /// What the field must satisfy.
        reason: &'static str,
    },
    /// A JSONL line is not valid JSON.
    #[error("line {line}: invalid JSON: {message}")]
    Json {
        /// 1-based line number.
        line: usize,
        /// The parser's message.
        message: String,
    },
    /// A JSONL line is JSON but a field is missing or malformed.
    #[error("line {line}: field `{field}`: {reason}")]
    Field {
        /// 1-based line number.
        line: usize,
        /// Field path, e.g. `gt_path[3][1]`.
        field: String,
        /// What is wrong.
        reason: String,
    },
    /// Two lines carry the same episode id.
    #[error("line {line}: duplicate episode id {id:?} (first seen on line {first_line})")]
    DuplicateId {
        /// 1-based line number of the repeat.
        line: usize,
        /// The id.
        id: String,
        /// 1-based line number of the first occurrence.
        first_line: usize,
    },
    /// Reading the input failed.
    #[error("line {line}: read error: {message}")]
    Io {
        /// 1-based line number being read.
        line: usize,
        /// The I/O error's message.
        message: String,
    },
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, MetricsError>;
