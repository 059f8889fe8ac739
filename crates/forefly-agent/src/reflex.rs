//! The depth reflex: a guard between the policy's action and the UAV that
//! reads only the agent's own depth views (issue 17: collisions).
//!
//! The five depth images are a point cloud around the UAV (each pixel's
//! surface point is its body-frame ray times its depth, metres along the
//! ray; clipped pixels, the sky, are left out). An action moves the UAV's
//! sphere (its radius plus [`ReflexConfig::clearance_m`]) along a segment;
//! the reflex finds how far the sphere travels before it touches a point
//! it approaches (a point already inside the clearance is kept off the
//! UAV's body only) and, where that is short of the action:
//!
//! 1. at least [`ReflexConfig::min_step_m`] free: the step is cut to the
//!    free distance (the direction kept);
//! 2. else the heading turned by ±30, ±60 and ±90 degrees (the nearest
//!    turn first) with the most free distance, when that is at least the
//!    minimum step;
//! 3. else a climb of [`ReflexConfig::climb_m`] (nothing above a UAV is seen,
//!    and the cities have no overhangs);
//!
//! and then, where [`ReflexConfig::floor_m`] is set (not by default), keeps
//! it that far above the surface the down view sees below it (a descent is
//! cut there; a move left shorter than the minimum step becomes a climb of
//! one).
//!
//! A stop is never touched, and a guarded action is never a stop. The
//! reflex is part of the agent, not of the policy: no oracle, no map, the
//! same depth the model reads; with blank views it has none and is off.
//! TravelUAV's rule assistant plays the same part (`bearing-avoid`).

use forefly_sim::{Action, CameraConfig, UavConfig, View};
use nalgebra::Vector3;

use crate::sweep::{BODY_MARGIN_M, sweep_free_m};

/// Whether the agent guards its actions with the depth reflex.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum Reflex {
    /// The policy's actions as they are.
    #[default]
    None,
    /// Guarded by [`DepthReflex`].
    Depth,
}

impl Reflex {
    /// Both.
    pub const ALL: [Reflex; 2] = [Reflex::None, Reflex::Depth];

    /// `none` or `depth`, as on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            Reflex::None => "none",
            Reflex::Depth => "depth",
        }
    }
}

impl std::fmt::Display for Reflex {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for Reflex {
    type Err = crate::AgentError;
    fn from_str(name: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|r| r.as_str() == name)
            .ok_or_else(|| crate::AgentError::UnknownReflex {
                name: name.to_owned(),
            })
    }
}

/// A floor the reflex was measured with (metres; not its default: on 200
/// training-split episodes no run trains on, one checkpoint held at 10 m
/// above what is below flew SR 42 against 54 % without, 38.5 % of its
/// flights timing out: the model stops only after descending lower,
/// docs/history/32-word-pointers-and-reflex.md).
pub const FLOOR_M: f64 = 10.0;

/// Down-view rays within this angle of the vertical measure the height
/// above the surface below (radians, about the UAV's own footprint).
const BELOW_HALF_ANGLE_RAD: f64 = 0.35;

/// The reflex's distances, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReflexConfig {
    /// Kept between the UAV's sphere and any seen surface.
    pub clearance_m: f64,
    /// The shortest step the reflex cuts an action to.
    pub min_step_m: f64,
    /// Its climb when no heading is free.
    pub climb_m: f64,
    /// The lowest the reflex lets the UAV descend above whatever the down
    /// view sees below it (metres; `None`, the default: to the world's own
    /// floor; [`FLOOR_M`] was measured and not adopted).
    pub floor_m: Option<f64>,
}

impl Default for ReflexConfig {
    fn default() -> Self {
        Self {
            clearance_m: 1.0,
            min_step_m: 1.0,
            climb_m: 3.0,
            floor_m: None,
        }
    }
}

/// The reflex for one camera rig and UAV (see the module documentation).
#[derive(Debug, Clone)]
pub struct DepthReflex {
    config: ReflexConfig,
    /// Every pixel's body-frame ray, the five views in [`View::ALL`] order.
    rays: Vec<Vector3<f64>>,
    max_depth_m: f64,
    uav: UavConfig,
}

impl DepthReflex {
    /// The reflex of `camera`'s five views for `uav`.
    pub fn new(config: ReflexConfig, camera: &CameraConfig, uav: UavConfig) -> Self {
        Self {
            config,
            rays: View::ALL
                .iter()
                .flat_map(|&v| camera.body_rays(v))
                .collect(),
            max_depth_m: camera.max_depth_m,
            uav,
        }
    }

    /// Depth values it reads per observation (five views).
    pub fn pixels(&self) -> usize {
        self.rays.len()
    }

    /// How far (metres, at most `reach_m`) the UAV's sphere moves along the
    /// unit body-frame `direction` before it touches a surface of
    /// `depth_m` (the five views' depths, metres along each ray, in
    /// [`View::ALL`] order).
    pub fn free_m(&self, depth_m: &[f32], direction: &Vector3<f64>, reach_m: f64) -> f64 {
        sweep_free_m(
            self.points(depth_m),
            direction,
            reach_m,
            self.uav.radius_m + self.config.clearance_m,
            self.uav.radius_m + BODY_MARGIN_M,
        )
    }

    /// The surface points of `depth_m` (body frame, metres), the clipped
    /// pixels (the sky) left out.
    fn points<'a>(&'a self, depth_m: &'a [f32]) -> impl Iterator<Item = Vector3<f64>> + 'a {
        let clip = self.max_depth_m - 1e-3;
        self.rays.iter().zip(depth_m).filter_map(move |(ray, &d)| {
            let d = f64::from(d);
            (d.is_finite() && d < clip).then(|| ray * d)
        })
    }

    /// The height above the surface below (metres: the nearest vertical
    /// distance the down view's central rays see; infinite when they see
    /// nothing within the depth clip).
    pub fn height_above_m(&self, depth_m: &[f32]) -> f64 {
        let per = self.rays.len() / View::ALL.len();
        let down = View::ALL.iter().position(|&v| v == View::Down).unwrap_or(4) * per;
        let cos = BELOW_HALF_ANGLE_RAD.cos();
        let clip = self.max_depth_m - 1e-3;
        self.rays[down..down + per]
            .iter()
            .zip(depth_m.get(down..down + per).unwrap_or(&[]))
            .filter(|(r, d)| -r.z >= cos && f64::from(**d) < clip)
            .map(|(r, &d)| f64::from(d) * -r.z)
            .fold(f64::INFINITY, f64::min)
    }

    /// `action` (body frame) guarded against the surfaces of `depth_m`.
    pub fn guard(&self, depth_m: &[f32], action: Action) -> Action {
        let guarded = self.avoid(depth_m, action);
        match self.config.floor_m {
            Some(floor) => self.keep_floor(depth_m, guarded, floor),
            None => guarded,
        }
    }

    /// `action`'s descent cut so the UAV stays `floor` metres above the
    /// surface below; a move left shorter than the minimum step becomes a
    /// climb of one (never a stop).
    fn keep_floor(&self, depth_m: &[f32], action: Action, floor: f64) -> Action {
        let n = action.direction.norm();
        if self.uav.is_stop(&action) || n.is_nan() || n <= 0.0 {
            return action;
        }
        let mut v = action.direction / n * action.magnitude_m.min(self.uav.max_step_m);
        let room = (self.height_above_m(depth_m) - floor).max(0.0);
        if v.z >= 0.0 || -v.z <= room {
            return action;
        }
        v.z = -room;
        let min = self.config.min_step_m.max(self.uav.stop_below_m * 2.0);
        if v.norm() < min {
            return Action {
                direction: Vector3::z(),
                magnitude_m: min,
            };
        }
        Action {
            direction: v.normalize(),
            magnitude_m: v.norm(),
        }
    }

    /// The obstacle part of [`DepthReflex::guard`] (module documentation).
    fn avoid(&self, depth_m: &[f32], action: Action) -> Action {
        let n = action.direction.norm();
        if self.uav.is_stop(&action) || n.is_nan() || n <= 0.0 || depth_m.len() != self.rays.len() {
            return action;
        }
        let dir = action.direction / n;
        let step = action.magnitude_m.min(self.uav.max_step_m);
        let free = self.free_m(depth_m, &dir, step);
        if free >= step {
            return action;
        }
        let min = self.config.min_step_m.max(self.uav.stop_below_m * 2.0);
        if free >= min {
            return Action {
                direction: dir,
                magnitude_m: free,
            };
        }
        let turned = [30.0f64, -30.0, 60.0, -60.0, 90.0, -90.0]
            .into_iter()
            .map(|deg| {
                let (s, c) = deg.to_radians().sin_cos();
                let d = Vector3::new(c * dir.x - s * dir.y, s * dir.x + c * dir.y, dir.z);
                let d = if d.norm() > 0.0 { d.normalize() } else { d };
                (d, self.free_m(depth_m, &d, step))
            })
            .filter(|(d, _)| d.xy().norm() > 1e-6)
            .fold(None::<(Vector3<f64>, f64)>, |best, (d, f)| match best {
                Some((_, bf)) if bf >= f => best,
                _ => Some((d, f)),
            });
        match turned {
            Some((d, f)) if f >= min => Action {
                direction: d,
                magnitude_m: f,
            },
            _ => Action {
                direction: Vector3::z(),
                magnitude_m: self.config.climb_m,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const FAR: f32 = 100.0;

    /// A 4 x 4 rig with every pixel clipped (open sky) but `near`.
    fn rig() -> (DepthReflex, CameraConfig) {
        let camera = CameraConfig {
            width: 4,
            height: 4,
            ..CameraConfig::default()
        };
        (
            DepthReflex::new(ReflexConfig::default(), &camera, UavConfig::default()),
            camera,
        )
    }

    /// Depths with a wall `metres` ahead filling the front view (each
    /// pixel's depth along its ray), the rest open.
    fn wall_ahead(camera: &CameraConfig, metres: f64) -> Vec<f32> {
        let mut depth = vec![FAR; 5 * 16];
        for (k, r) in camera.body_rays(View::Front).iter().enumerate() {
            depth[k] = (metres / r.x) as f32;
        }
        depth
    }

    fn forward(m: f64) -> Action {
        Action {
            direction: Vector3::x(),
            magnitude_m: m,
        }
    }

    #[test]
    fn open_space_and_stops_pass_untouched() {
        let (reflex, _) = rig();
        let open = vec![FAR; reflex.pixels()];
        assert_eq!(reflex.guard(&open, forward(10.0)), forward(10.0));
        assert_eq!(reflex.free_m(&open, &Vector3::x(), 10.0), 10.0);
        let (_, camera) = rig();
        let wall = wall_ahead(&camera, 3.0);
        assert_eq!(reflex.guard(&wall, Action::STOP), Action::STOP);
    }

    #[test]
    fn a_wall_ahead_cuts_the_step_to_where_the_sphere_would_touch_it() {
        let (reflex, camera) = rig();
        // The nearest wall point on the flight line is the one whose ray
        // is nearest x; the 4 x 4 front view's central rays are
        // (1, ±0.25, ±0.25)/|.|, points (8, ±2, ±2) for a wall 8 m ahead, 2.83 m
        // off the line, outside the 2 m sphere; the segment's end reaches
        // x = 8 - 2 = 6 along the line only where the wall is; with no
        // point inside 2 m of the line, the sphere never touches: the
        // whole 10 m is free. A wall 3 m ahead: points (3, ±0.75, ±0.75),
        // 1.06 m off the line: touching at 3 - sqrt(4 - 1.125) = 1.304 m.
        let far = wall_ahead(&camera, 8.0);
        assert_eq!(reflex.free_m(&far, &Vector3::x(), 10.0), 10.0);
        let near = wall_ahead(&camera, 3.0);
        let free = reflex.free_m(&near, &Vector3::x(), 10.0);
        let want = 3.0 - (4.0f64 - 2.0 * 0.75 * 0.75).sqrt();
        assert!((free - want).abs() < 1e-5, "{free} against {want}");
        let cut = reflex.guard(&near, forward(10.0));
        assert_eq!(cut.direction, Vector3::x());
        assert!((cut.magnitude_m - want).abs() < 1e-5);
    }

    #[test]
    fn a_blocked_heading_turns_and_a_boxed_in_uav_climbs() {
        let (reflex, camera) = rig();
        // A wall 2.5 m ahead: under a metre forward (0.71 m), so the
        // freest heading: along the wall (90 degrees, the first of the two
        // equal ones) the whole step is free.
        let near = wall_ahead(&camera, 2.5);
        let turned = reflex.guard(&near, forward(5.0));
        assert!(
            (turned.direction - Vector3::y()).norm() < 1e-12,
            "{turned:?}"
        );
        assert_eq!(turned.magnitude_m, 5.0);
        assert!(!UavConfig::default().is_stop(&turned));
        // 1.5 m from a wall (inside the clearance) the wall's far points
        // still block every heading within 1 m: climb.
        assert_eq!(
            reflex.guard(&wall_ahead(&camera, 1.5), forward(5.0)),
            Action {
                direction: Vector3::z(),
                magnitude_m: 3.0
            }
        );
        // Surfaces 1 m away in every view: climb.
        let boxed = vec![1.0f32; reflex.pixels()];
        assert_eq!(
            reflex.guard(&boxed, forward(5.0)),
            Action {
                direction: Vector3::z(),
                magnitude_m: 3.0
            }
        );
    }

    #[test]
    fn descents_stop_at_the_floor_above_what_is_below() {
        let camera = CameraConfig {
            width: 4,
            height: 4,
            ..CameraConfig::default()
        };
        let config = ReflexConfig {
            floor_m: Some(FLOOR_M),
            ..ReflexConfig::default()
        };
        let reflex = DepthReflex::new(config, &camera, UavConfig::default());
        let ground = |metres: f64| {
            let mut depth = vec![FAR; 5 * 16];
            for (k, r) in camera.body_rays(View::Down).iter().enumerate() {
                depth[4 * 16 + k] = (metres / -r.z) as f32;
            }
            depth
        };
        let at12 = ground(12.0);
        assert!((reflex.height_above_m(&at12) - 12.0).abs() < 1e-5);
        let down = |x: f64, m: f64| Action {
            direction: Vector3::new(x, 0.0, -1.0).normalize(),
            magnitude_m: m,
        };
        // Straight down 5 m from 12 m: 2 m of room above the 10 m floor.
        let cut = reflex.guard(&at12, down(0.0, 5.0));
        assert!((cut.direction - -Vector3::z()).norm() < 1e-9);
        assert!((cut.magnitude_m - 2.0).abs() < 1e-5);
        // A glide keeps its forward part and loses the rest of its drop.
        let glide = reflex.guard(&at12, down(1.0, 10.0));
        let v = glide.direction * glide.magnitude_m;
        let s = 10.0 / 2f64.sqrt();
        assert!((v - Vector3::new(s, 0.0, -2.0)).norm() < 1e-5, "{v:?}");
        // Half a metre of room for a vertical descent: a climb of a step.
        assert_eq!(
            reflex.guard(&ground(10.5), down(0.0, 5.0)),
            Action {
                direction: Vector3::z(),
                magnitude_m: 1.0
            }
        );
        // Climbs, level flight and stops pass.
        assert_eq!(reflex.guard(&at12, forward(5.0)), forward(5.0));
        assert_eq!(reflex.guard(&at12, Action::STOP), Action::STOP);
    }

    #[test]
    fn names_read_back() {
        for r in Reflex::ALL {
            assert_eq!(r.as_str().parse::<Reflex>().expect("name"), r);
        }
        assert!("wall".parse::<Reflex>().is_err());
    }
}
