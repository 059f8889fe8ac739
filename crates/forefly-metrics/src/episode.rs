//! One evaluated episode: the ground truth and what the agent executed.

use std::fmt;

use nalgebra::Point3;

use crate::error::{MetricsError, Result};

/// The benchmark split an episode belongs to (TravelUAV: seen, unseen map,
/// unseen object).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Split {
    /// Maps and objects seen in training.
    Seen,
    /// Held-out maps.
    UnseenMap,
    /// Held-out target objects.
    UnseenObject,
}

impl Split {
    /// Every split, in table order.
    pub const ALL: [Split; 3] = [Split::Seen, Split::UnseenMap, Split::UnseenObject];

    /// The name used in files: `seen`, `unseen_map`, `unseen_object`.
    pub fn as_str(self) -> &'static str {
        match self {
            Split::Seen => "seen",
            Split::UnseenMap => "unseen_map",
            Split::UnseenObject => "unseen_object",
        }
    }

    /// Parses a file name of a split.
    pub fn from_name(name: &str) -> Option<Split> {
        Split::ALL.into_iter().find(|s| s.as_str() == name)
    }
}

impl fmt::Display for Split {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// An evaluated episode (positions in metres).
#[derive(Debug, Clone, PartialEq)]
pub struct Episode {
    /// Unique episode id.
    pub id: String,
    /// Its split.
    pub split: Split,
    /// The ground-truth route, start to end (at least one position).
    pub gt_path: Vec<Point3<f64>>,
    /// The target object's position.
    pub target: Point3<f64>,
    /// The executed positions, start included (at least one).
    pub path: Vec<Point3<f64>>,
    /// Whether the agent issued a stop (rather than running out of steps).
    pub stopped: bool,
    /// Whether the episode ended in a collision.
    pub collided: bool,
}

impl Episode {
    /// Checks that both paths are non-empty and every coordinate is finite.
    pub fn validate(&self) -> Result<()> {
        for (field, path) in [("gt_path", &self.gt_path), ("path", &self.path)] {
            if path.is_empty() {
                return Err(MetricsError::EmptyPath {
                    episode: self.id.clone(),
                    field,
                });
            }
            for (index, p) in path.iter().enumerate() {
                self.check_finite(field, index, p)?;
            }
        }
        self.check_finite("target", 0, &self.target)
    }

    fn check_finite(&self, field: &'static str, index: usize, p: &Point3<f64>) -> Result<()> {
        match p.coords.iter().find(|v| !v.is_finite()) {
            Some(&value) => Err(MetricsError::NonFinite {
                episode: self.id.clone(),
                field,
                index,
                value,
            }),
            None => Ok(()),
        }
    }
}

/// Length of a polyline, metres (sum of segment lengths; 0 for one point).
pub fn path_length_m(path: &[Point3<f64>]) -> f64 {
    path.windows(2).map(|w| (w[1] - w[0]).norm()).sum()
}
