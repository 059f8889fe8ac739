//! The crate's one error type.

use std::fmt;

/// A coordinate axis, used to name the offending component of a position.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Axis {
    /// The first component.
    X,
    /// The second component.
    Y,
    /// The third component.
    Z,
}

impl Axis {
    pub(crate) const ALL: [Axis; 3] = [Axis::X, Axis::Y, Axis::Z];
}

impl fmt::Display for Axis {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Axis::X => "x",
            Axis::Y => "y",
            Axis::Z => "z",
        })
    }
}

/// Everything that can go wrong when building anchors.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AnchorError {
    /// The trajectory holds no state at all.
    #[error("trajectory is empty: at least one position is required")]
    EmptyTrajectory,
    /// A coordinate is NaN or infinite.
    #[error("position {index}: {axis} coordinate is not finite ({value})")]
    NonFinite {
        /// 0-based state index.
        index: usize,
        /// The offending axis.
        axis: Axis,
        /// The value found.
        value: f64,
    },
    /// The step into state `index` is so long that its length or the cumulative
    /// travelled distance overflows `f64`.
    #[error("position {index}: travelled distance overflows (step length {step_m} m)")]
    DistanceOverflow {
        /// 0-based state index.
        index: usize,
        /// The computed length of the step into `index`, in metres.
        step_m: f64,
    },
    /// A configuration field is outside its domain.
    #[error("invalid anchor config: {field} = {value}: {reason}")]
    InvalidConfig {
        /// Field name, as in [`crate::AnchorConfig`].
        field: &'static str,
        /// The value given.
        value: f64,
        /// What the field must satisfy.
        reason: &'static str,
    },
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, AnchorError>;
