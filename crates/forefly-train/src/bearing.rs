//! The `bearing` baseline: a hand-written policy that reads only the
//! navigation aids of the guidance token ([`crate::guidance`]), never the
//! views, the map or the target's distance. It shows what the aids alone are
//! worth, so a table can show what a learned model adds over them.
//!
//! Climb to cruise altitude; fly the start-to-target bearing, steering back
//! to the start-target line; when the landing notice fires (the target in
//! the down camera), glide down at 45 degrees along the bearing and stop
//! near the start's altitude plus [`BearingPolicy::STOP_ABOVE_START_M`].

use forefly_sim::{Action, EpisodeSpec, Observation, Policy, World};
use nalgebra::Vector3;

use crate::guidance::{GUIDANCE_SCALE_M, GUIDANCE_Z_SCALE_M, GuidanceConfig, guidance};

/// Flies the guidance alone (see the module docs).
#[derive(Debug, Clone)]
pub struct BearingPolicy {
    cfg: GuidanceConfig,
    cruise_above_start_m: f64,
    step_m: f64,
    start: [f64; 3],
    target: [f64; 3],
    landing: bool,
}

impl BearingPolicy {
    /// Stops once this close to the start's altitude on the way down, metres
    /// (the expert's routes end 8 m above the target; starts are at 5 m).
    pub const STOP_ABOVE_START_M: f64 = 3.0;
    /// Metres ahead on the start-target line the policy steers at.
    pub const LOOKAHEAD_M: f64 = 30.0;

    /// Cruise `cruise_above_start_m` above the start at `step_m` per step.
    pub fn new(cfg: GuidanceConfig, cruise_above_start_m: f64, step_m: f64) -> Self {
        Self {
            cfg,
            cruise_above_start_m,
            step_m,
            start: [0.0; 3],
            target: [0.0; 3],
            landing: false,
        }
    }
}

impl Policy for BearingPolicy {
    fn name(&self) -> &str {
        "bearing"
    }
    fn needs_views(&self) -> bool {
        false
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
        let (direction, magnitude_m) = if self.landing {
            if up_m <= Self::STOP_ABOVE_START_M {
                return Ok(Action::STOP);
            }
            let drop = (up_m - Self::STOP_ABOVE_START_M).min(self.step_m);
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
