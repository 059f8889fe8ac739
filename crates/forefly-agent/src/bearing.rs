//! The `bearing` baseline: a hand-written policy that reads only the
//! navigation aids of the guidance token ([`crate::guidance`]), never the
//! views, the map or the target's distance. It shows what the aids alone are
//! worth, so a table can show what a learned model adds over them.
//!
//! Climb to cruise altitude; fly the start-to-target bearing, steering back
//! to the start-target line; when the landing notice fires (the target in
//! the down camera), glide down at 45 degrees along the bearing and stop at
//! the altitude the expert's routes end at (given as metres above the
//! start, as the cruise altitude is).
//!
//! `bearing-avoid` ([`BearingPolicy::with_avoidance`]) adds TravelUAV's rule
//! assistant on top: from the depth of the views (the nearest surface in the
//! middle third of the rows, about the horizon), it climbs when the front is
//! nearer than [`BearingPolicy::FRONT_CLIMB_M`] and turns away from the
//! nearer side when a side view is nearer than [`BearingPolicy::SIDE_TURN_M`].
//! Both stop on the ideal landing notice: they are baselines at TravelUAV's
//! ground-truth assistant level, never part of the model's policy.

use forefly_sim::{Action, EpisodeSpec, Observation, Policy, World};
use nalgebra::Vector3;

use crate::guidance::{GUIDANCE_SCALE_M, GUIDANCE_Z_SCALE_M, GuidanceConfig, guidance};

/// Flies the guidance alone (see the module docs).
#[derive(Debug, Clone)]
pub struct BearingPolicy {
    cfg: GuidanceConfig,
    cruise_above_start_m: f64,
    stop_above_start_m: f64,
    step_m: f64,
    start: [f64; 3],
    target: [f64; 3],
    landing: bool,
    avoid: bool,
}

impl BearingPolicy {
    /// Metres ahead on the start-target line the policy steers at.
    pub const LOOKAHEAD_M: f64 = 30.0;

    /// Cruise `cruise_above_start_m` above the start at `step_m` per step
    /// and stop, on the way down, `stop_above_start_m` above it (metres; the
    /// expert's cruise and final hover: [`crate::Baseline::policy`]).
    pub fn new(
        cfg: GuidanceConfig,
        cruise_above_start_m: f64,
        stop_above_start_m: f64,
        step_m: f64,
    ) -> Self {
        Self {
            cfg,
            cruise_above_start_m,
            stop_above_start_m,
            step_m,
            start: [0.0; 3],
            target: [0.0; 3],
            landing: false,
            avoid: false,
        }
    }

    /// Front depth under which `bearing-avoid` climbs, metres.
    pub const FRONT_CLIMB_M: f64 = 10.0;
    /// Side depth under which `bearing-avoid` turns away, metres.
    pub const SIDE_TURN_M: f64 = 7.0;
    /// How far `bearing-avoid` turns away from a near side, radians.
    pub const TURN_AWAY_RAD: f64 = std::f64::consts::FRAC_PI_4;

    /// The same policy with the depth rule of `bearing-avoid` (module docs).
    pub fn with_avoidance(self) -> Self {
        Self {
            avoid: true,
            ..self
        }
    }
}

/// The nearest surface in the middle third of a view's rows, metres.
fn near_depth_m(v: &forefly_sim::ViewImage) -> f64 {
    let (w, h) = (v.width, v.height);
    let rows = h / 3..(2 * h).div_ceil(3);
    v.depth_m[rows.start * w..rows.end * w]
        .iter()
        .fold(f64::INFINITY, |m, &d| m.min(f64::from(d)))
}

impl Policy for BearingPolicy {
    fn name(&self) -> &str {
        if self.avoid {
            "bearing-avoid"
        } else {
            "bearing"
        }
    }
    fn needs_views(&self) -> bool {
        self.avoid
    }
    fn reset(&mut self, episode: &EpisodeSpec, _world: &World) -> forefly_sim::Result<()> {
        let (s, t) = (episode.start.position, episode.target.position);
        self.start = [s.x, s.y, s.z];
        self.target = [t.x, t.y, t.z];
        self.landing = false;
        Ok(())
    }
    fn act(&mut self, obs: &Observation) -> forefly_sim::Result<Action> {
        let p = obs.pose.position;
        let g = guidance(
            self.start,
            self.target,
            [p.x, p.y, p.z],
            obs.pose.yaw_rad,
            &self.cfg,
        );
        let bearing = f64::from(g[1]).atan2(f64::from(g[0]));
        let left_m = f64::from(g[3]) * GUIDANCE_SCALE_M;
        let up_m = f64::from(g[4]) * GUIDANCE_Z_SCALE_M;
        self.landing |= g[5] > 0.5;
        // The rule assistant's depth readings: front, left, right.
        let near = match (&obs.views, self.avoid) {
            (Some(v), true) => Some([0, 2, 3].map(|k| near_depth_m(&v[k]))),
            _ => None,
        };
        let stopping = self.landing && up_m <= self.stop_above_start_m;
        if let Some([front, ..]) = near
            && front < Self::FRONT_CLIMB_M
            && !stopping
        {
            return Ok(Action {
                direction: Vector3::z(),
                magnitude_m: self.step_m,
            });
        }
        let away = match near {
            Some([_, left, right]) if left.min(right) < Self::SIDE_TURN_M => {
                if left < right {
                    -Self::TURN_AWAY_RAD
                } else {
                    Self::TURN_AWAY_RAD
                }
            }
            _ => 0.0,
        };
        let bearing = bearing + away;
        let (direction, magnitude_m) = if self.landing {
            if up_m <= self.stop_above_start_m {
                return Ok(Action::STOP);
            }
            let drop = (up_m - self.stop_above_start_m).min(self.step_m);
            (
                Vector3::new(bearing.cos(), bearing.sin(), -1.0),
                drop * std::f64::consts::SQRT_2,
            )
        } else if up_m < self.cruise_above_start_m - 1.0 {
            (
                Vector3::z(),
                (self.cruise_above_start_m - up_m).min(self.step_m),
            )
        } else {
            let heading = bearing - left_m.atan2(Self::LOOKAHEAD_M);
            let climb = (self.cruise_above_start_m - up_m) / self.step_m;
            (
                Vector3::new(heading.cos(), heading.sin(), climb),
                self.step_m,
            )
        };
        Ok(Action {
            direction: direction.normalize(),
            magnitude_m,
        })
    }
}

#[cfg(test)]
mod tests {
    use forefly_metrics::Split;
    use forefly_sim::{EnvConfig, PlannerConfig, Purpose, SimEnv, find_episode, rollout};

    use crate::Baseline;

    /// The aids alone: every stop ends where the expert's routes end (the
    /// final hover), and some of the first episodes succeed.
    #[test]
    fn it_stops_at_the_experts_final_altitude() {
        let cfg = EnvConfig {
            render: false,
            ..EnvConfig::default()
        };
        let mut env = SimEnv::new(cfg).expect("valid");
        let mut policy = Baseline::Bearing.policy(0, &cfg);
        assert!(!policy.needs_views());
        let hover = PlannerConfig::default().final_altitude_m;
        let (mut stops, mut near) = (0, 0);
        for k in 0..8 {
            let (_, spec) = find_episode(Split::Seen, Purpose::Eval, k, |s, m| env.world_for(s, m))
                .expect("episode");
            let episode = rollout(&mut env, policy.as_mut(), &spec).expect("flies");
            let last = episode.path.last().copied().expect("non-empty");
            if episode.stopped {
                stops += 1;
                assert!(
                    (last.z - hover).abs() < 1e-6,
                    "{}: stopped at {} m",
                    spec.id,
                    last.z
                );
                near += usize::from((last - spec.target.position).norm() <= 20.0);
            } else {
                assert!(
                    episode.collided,
                    "{}: neither stopped nor collided",
                    spec.id
                );
            }
        }
        assert!(
            stops > 0 && near > 0,
            "{stops} stops, {near} near the target"
        );
    }
}
