//! The crate's one error type.

use forefly_anchors::AnchorError;

/// Everything that can go wrong when updating the dual memory.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MemoryError {
    /// The position of a frame was rejected by the anchor tracker.
    #[error(transparent)]
    Anchor(#[from] AnchorError),
    /// A frame carries the wrong number of local tokens.
    #[error("frame {index}: expected {expected} local tokens, got {got}")]
    LocalTokenCount {
        /// 0-based frame index.
        index: usize,
        /// `N` of the config.
        expected: usize,
        /// Tokens given.
        got: usize,
    },
    /// A configuration field is outside its domain.
    #[error("invalid memory config: {field} = {value}: {reason}")]
    InvalidConfig {
        /// Field name, as in [`crate::MemoryConfig`].
        field: &'static str,
        /// The value given.
        value: usize,
        /// What the field must satisfy.
        reason: &'static str,
    },
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, MemoryError>;
