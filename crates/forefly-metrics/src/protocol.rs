//! The TravelUAV evaluation protocol for one episode.
//!
//! ```text
//! NE      = |p_final - g_last|                       (metres)
//! success = stopped ∧ ¬collided ∧ |p_final - target| <= r
//! oracle  = ∃ i: |p_i - target| <= r
//! SPL     = success · L / max(L, P),  L = max(len(gt) - r, 0),  P = len(path)
//!           (SPL = success when max(L, P) = 0)
//! Easy    ⇔ len(gt) <= hard_from
//! ```

use nalgebra::Point3;

use crate::episode::{Episode, path_length_m};
use crate::error::{MetricsError, Result};

/// Protocol parameters (TravelUAV: `r = 20 m`, Hard beyond 250 m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Protocol {
    /// Success radius `r` around the target, metres.
    pub success_radius_m: f64,
    /// Episodes whose ground-truth path is longer than this (metres) are Hard.
    pub hard_from_m: f64,
}

impl Default for Protocol {
    fn default() -> Self {
        Self {
            success_radius_m: 20.0,
            hard_from_m: 250.0,
        }
    }
}

/// Easy or Hard, by ground-truth path length.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Difficulty {
    /// `len(gt) <= hard_from_m`.
    Easy,
    /// `len(gt) > hard_from_m`.
    Hard,
}

/// How an episode ended: exactly one of these holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum EndState {
    /// Stopped within `r` of the target without a collision.
    Success,
    /// Stopped, without a collision, farther than `r` from the target.
    StoppedFar,
    /// Ended in a collision.
    Collided,
    /// Ran out of steps without stopping or colliding.
    TimedOut,
}

impl EndState {
    /// Every end state, in table order.
    pub const ALL: [EndState; 4] = [
        EndState::Success,
        EndState::StoppedFar,
        EndState::Collided,
        EndState::TimedOut,
    ];

    /// Its key in JSON reports.
    pub fn as_str(self) -> &'static str {
        match self {
            EndState::Success => "success",
            EndState::StoppedFar => "stopped_far",
            EndState::Collided => "collided",
            EndState::TimedOut => "timed_out",
        }
    }
}

/// The per-episode quantities every metric is computed from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outcome {
    /// Navigation error: final position to the last ground-truth position, metres.
    pub ne_m: f64,
    /// TravelUAV success.
    pub success: bool,
    /// Oracle success.
    pub oracle_success: bool,
    /// Success weighted by path length, in `[0, 1]`.
    pub spl: f64,
    /// Ground-truth path length, metres.
    pub gt_length_m: f64,
    /// Executed path length, metres.
    pub path_length_m: f64,
    /// Easy or Hard.
    pub difficulty: Difficulty,
    /// How the episode ended.
    pub end: EndState,
}

impl Protocol {
    /// Checks the parameters.
    pub fn validate(&self) -> Result<()> {
        for (field, value) in [
            ("success_radius_m", self.success_radius_m),
            ("hard_from_m", self.hard_from_m),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(MetricsError::InvalidProtocol {
                    field,
                    value,
                    reason: "must be finite and >= 0",
                });
            }
        }
        Ok(())
    }

    /// Scores one episode (validated first).
    pub fn evaluate(&self, episode: &Episode) -> Result<Outcome> {
        self.validate()?;
        episode.validate()?;
        let r = self.success_radius_m;
        let dist = |p: &Point3<f64>, q: &Point3<f64>| (p - q).norm();
        // Both paths are non-empty after validation.
        let (Some(last), Some(gt_last)) = (episode.path.last(), episode.gt_path.last()) else {
            unreachable!("validated paths are non-empty");
        };
        let gt_length_m = path_length_m(&episode.gt_path);
        let path_length_m = path_length_m(&episode.path);
        // Finite coordinates can still be too far apart for f64 (1e308 and
        // -1e308): an infinite length or error is refused, not reported.
        for (quantity, value) in [
            ("gt_path length", gt_length_m),
            ("path length", path_length_m),
            ("navigation error", dist(last, gt_last)),
            ("distance to the target", dist(last, &episode.target)),
        ] {
            if !value.is_finite() {
                return Err(MetricsError::Overflow {
                    episode: episode.id.clone(),
                    quantity,
                });
            }
        }
        let success = episode.stopped && !episode.collided && dist(last, &episode.target) <= r;
        let oracle_success = episode.path.iter().any(|p| dist(p, &episode.target) <= r);
        let reference = (gt_length_m - r).max(0.0);
        let denom = reference.max(path_length_m);
        let spl = match (success, denom > 0.0) {
            (false, _) => 0.0,
            (true, true) => reference / denom,
            (true, false) => 1.0,
        };
        let end = match (episode.collided, episode.stopped, success) {
            (true, _, _) => EndState::Collided,
            (false, true, true) => EndState::Success,
            (false, true, false) => EndState::StoppedFar,
            (false, false, _) => EndState::TimedOut,
        };
        Ok(Outcome {
            end,
            ne_m: dist(last, gt_last),
            success,
            oracle_success,
            spl,
            gt_length_m,
            path_length_m,
            difficulty: if gt_length_m <= self.hard_from_m {
                Difficulty::Easy
            } else {
                Difficulty::Hard
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::episode::Split;

    fn ep(gt: &[(f64, f64)], path: &[(f64, f64)], target: (f64, f64)) -> Episode {
        let pts = |v: &[(f64, f64)]| v.iter().map(|&(x, y)| Point3::new(x, y, 0.0)).collect();
        Episode {
            id: "e".into(),
            split: Split::Seen,
            gt_path: pts(gt),
            target: Point3::new(target.0, target.1, 0.0),
            path: pts(path),
            stopped: true,
            collided: false,
        }
    }

    #[test]
    fn exact_values_for_a_successful_detour() {
        // gt 100 m east; the agent flies 60 east, 30 north, back 30 south, 40 east.
        let e = ep(
            &[(0.0, 0.0), (100.0, 0.0)],
            &[
                (0.0, 0.0),
                (60.0, 0.0),
                (60.0, 30.0),
                (60.0, 0.0),
                (95.0, 0.0),
            ],
            (100.0, 0.0),
        );
        let o = Protocol::default().evaluate(&e).expect("valid");
        assert_eq!(o.ne_m, 5.0);
        assert!(o.success && o.oracle_success);
        assert_eq!(o.gt_length_m, 100.0);
        assert_eq!(o.path_length_m, 155.0);
        assert_eq!(o.spl, 80.0 / 155.0);
        assert_eq!(o.difficulty, Difficulty::Easy);
    }

    #[test]
    fn success_needs_stop_no_collision_and_radius() {
        let base = ep(
            &[(0.0, 0.0), (300.0, 0.0)],
            &[(0.0, 0.0), (280.0, 0.0)],
            (300.0, 0.0),
        );
        let p = Protocol::default();
        let o = p.evaluate(&base).expect("valid");
        assert!(o.success, "exactly on the radius counts");
        assert_eq!(o.spl, 1.0);
        assert_eq!(o.difficulty, Difficulty::Hard);
        let mut e = base.clone();
        e.stopped = false;
        let o = p.evaluate(&e).expect("valid");
        assert!(!o.success && o.oracle_success);
        assert_eq!(o.spl, 0.0);
        let mut e = base.clone();
        e.collided = true;
        assert!(!p.evaluate(&e).expect("valid").success);
        // Passing by the target and stopping far away: oracle only.
        let e = ep(
            &[(0.0, 0.0), (300.0, 0.0)],
            &[(0.0, 0.0), (300.0, 0.0), (300.0, 100.0)],
            (300.0, 0.0),
        );
        let o = p.evaluate(&e).expect("valid");
        assert!(!o.success && o.oracle_success);
        assert_eq!(o.ne_m, 100.0);
    }

    #[test]
    fn spl_when_reference_and_path_are_zero() {
        // Start inside the radius, gt shorter than r, agent stops at once.
        let e = ep(&[(0.0, 0.0), (10.0, 0.0)], &[(0.0, 0.0)], (10.0, 0.0));
        let o = Protocol::default().evaluate(&e).expect("valid");
        assert!(o.success);
        assert_eq!(o.spl, 1.0);
    }

    #[test]
    fn bad_input_is_a_typed_error() {
        let mut e = ep(&[(0.0, 0.0)], &[], (0.0, 0.0));
        assert!(matches!(
            Protocol::default().evaluate(&e),
            Err(MetricsError::EmptyPath { field: "path", .. })
        ));
        e.path = vec![Point3::new(0.0, f64::NAN, 0.0)];
        assert!(matches!(
            Protocol::default().evaluate(&e),
            Err(MetricsError::NonFinite {
                field: "path",
                index: 0,
                ..
            })
        ));
        let bad = Protocol {
            success_radius_m: -1.0,
            ..Protocol::default()
        };
        assert!(matches!(
            bad.validate(),
            Err(MetricsError::InvalidProtocol { .. })
        ));
    }

    #[test]
    fn every_episode_has_exactly_one_end_state() {
        let p = Protocol::default();
        let near = ep(
            &[(0.0, 0.0), (100.0, 0.0)],
            &[(0.0, 0.0), (95.0, 0.0)],
            (100.0, 0.0),
        );
        let far = ep(
            &[(0.0, 0.0), (100.0, 0.0)],
            &[(0.0, 0.0), (50.0, 0.0)],
            (100.0, 0.0),
        );
        let end = |e: &Episode| p.evaluate(e).expect("valid").end;
        assert_eq!(end(&near), EndState::Success);
        assert_eq!(end(&far), EndState::StoppedFar);
        let crashed = Episode {
            collided: true,
            ..near.clone()
        };
        assert_eq!(end(&crashed), EndState::Collided);
        let flying = Episode {
            stopped: false,
            ..near
        };
        assert_eq!(end(&flying), EndState::TimedOut);
        assert_eq!(
            EndState::ALL.map(EndState::as_str),
            ["success", "stopped_far", "collided", "timed_out"]
        );
    }
}
