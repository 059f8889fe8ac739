//! UAV kinematics: a waypoint action in the body frame moves the UAV, its yaw
//! follows the horizontal motion, altitude stays within bounds, and a step
//! whose swept sphere touches geometry is a collision (TravelUAV ends the
//! episode there).
//!
//! The action is the paper's `a_t = (d, Δρ)`: a unit direction `d` in the
//! current body frame (`x` forward, `y` left, `z` up) and a magnitude
//! `Δρ >= 0` in metres. A magnitude below `stop_below_m` is the stop action.

use nalgebra::{Point3, Rotation3, Vector3};

use crate::error::{Result, SimError};

/// Position (metres, world frame) and heading (radians, counter-clockwise
/// from +x).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Position, metres.
    pub position: Point3<f64>,
    /// Yaw, radians.
    pub yaw_rad: f64,
}

impl Pose {
    /// World vector of a body-frame vector.
    pub fn body_to_world(&self, v: &Vector3<f64>) -> Vector3<f64> {
        Rotation3::from_axis_angle(&Vector3::z_axis(), self.yaw_rad) * v
    }

    /// Body-frame vector of a world vector.
    pub fn world_to_body(&self, v: &Vector3<f64>) -> Vector3<f64> {
        Rotation3::from_axis_angle(&Vector3::z_axis(), -self.yaw_rad) * v
    }
}

/// A waypoint action `(d, Δρ)` in the body frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Action {
    /// Unit direction in the body frame (normalised on use).
    pub direction: Vector3<f64>,
    /// Magnitude `Δρ`, metres.
    pub magnitude_m: f64,
}

impl Action {
    /// The stop action (magnitude 0).
    pub const STOP: Action = Action {
        direction: Vector3::new(1.0, 0.0, 0.0),
        magnitude_m: 0.0,
    };

    /// The action that moves by the body-frame vector `delta`.
    pub fn toward(delta: Vector3<f64>) -> Action {
        let m = delta.norm();
        if m > 0.0 {
            Action {
                direction: delta / m,
                magnitude_m: m,
            }
        } else {
            Action::STOP
        }
    }
}

/// Flight limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UavConfig {
    /// Longest step, metres; longer actions are clamped.
    pub max_step_m: f64,
    /// A magnitude below this is the stop action, metres.
    pub stop_below_m: f64,
    /// Altitude bounds, metres above ground.
    pub min_altitude_m: f64,
    /// Altitude bounds, metres above ground.
    pub max_altitude_m: f64,
    /// Radius of the collision sphere, metres.
    pub radius_m: f64,
}

impl Default for UavConfig {
    fn default() -> Self {
        Self {
            max_step_m: 10.0,
            stop_below_m: 0.5,
            min_altitude_m: 2.0,
            max_altitude_m: 120.0,
            radius_m: 1.0,
        }
    }
}

impl UavConfig {
    /// Checks the parameters.
    pub fn validate(&self) -> Result<()> {
        let fields = [
            ("max_step_m", self.max_step_m),
            ("stop_below_m", self.stop_below_m),
            ("min_altitude_m", self.min_altitude_m),
            ("max_altitude_m", self.max_altitude_m),
            ("radius_m", self.radius_m),
        ];
        for (field, v) in fields {
            if !(v.is_finite() && v >= 0.0) {
                return Err(SimError::InvalidConfig {
                    field,
                    value: v.to_string(),
                    reason: "must be finite and >= 0",
                });
            }
        }
        if self.min_altitude_m >= self.max_altitude_m {
            return Err(SimError::InvalidConfig {
                field: "min_altitude_m",
                value: self.min_altitude_m.to_string(),
                reason: "must be below max_altitude_m",
            });
        }
        if self.stop_below_m >= self.max_step_m {
            return Err(SimError::InvalidConfig {
                field: "stop_below_m",
                value: self.stop_below_m.to_string(),
                reason: "must be below max_step_m",
            });
        }
        Ok(())
    }

    /// Whether `action` is the stop action.
    pub fn is_stop(&self, action: &Action) -> bool {
        action.magnitude_m < self.stop_below_m
    }

    /// The pose after `action` (ignoring collisions): the body-frame
    /// direction is normalised, the magnitude clamped to `max_step_m`, the
    /// altitude clamped to the bounds, and the yaw set to the horizontal
    /// direction of motion (kept when the motion is vertical).
    pub fn next_pose(&self, pose: &Pose, action: &Action, step: usize) -> Result<Pose> {
        for (field, v) in [
            ("direction", action.direction.x),
            ("direction", action.direction.y),
            ("direction", action.direction.z),
            ("magnitude", action.magnitude_m),
        ] {
            if !v.is_finite() {
                return Err(SimError::NonFiniteAction {
                    step,
                    field,
                    value: v,
                });
            }
        }
        let n = action.direction.norm();
        if n == 0.0 || action.magnitude_m < 0.0 {
            return Ok(*pose);
        }
        let world =
            pose.body_to_world(&(action.direction / n)) * action.magnitude_m.min(self.max_step_m);
        let mut p = pose.position + world;
        p.z = p.z.clamp(self.min_altitude_m, self.max_altitude_m);
        Ok(Pose {
            position: p,
            yaw_rad: heading_after(pose.yaw_rad, &(p - pose.position)),
        })
    }
}

/// Horizontal motion up to this does not turn the UAV, metres: the heading
/// follows real horizontal flight, not the sideways drift of a climb or a
/// descent (a policy's near-vertical step drifts by decimetres, which with a
/// millimetre threshold swung the yaw by tens of degrees per climb step). The
/// same half metre below which an action is a stop.
pub const HEADING_MIN_MOTION_M: f64 = 0.5;

/// The yaw after a move of `delta` (metres) from heading `yaw_rad`: the yaw
/// follows the horizontal motion, and stays where it was when that motion is
/// below [`HEADING_MIN_MOTION_M`] (a vertical move). Radians, counter-clockwise
/// from +x.
pub fn heading_after(yaw_rad: f64, delta: &Vector3<f64>) -> f64 {
    let h = Vector3::new(delta.x, delta.y, 0.0);
    if h.norm() > HEADING_MIN_MOTION_M {
        h.y.atan2(h.x)
    } else {
        yaw_rad
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn body_frame_moves_and_yaw_follows() {
        let cfg = UavConfig::default();
        let pose = Pose {
            position: Point3::new(0.0, 0.0, 10.0),
            yaw_rad: FRAC_PI_2,
        };
        // Forward while facing +y moves along +y.
        let next = cfg
            .next_pose(
                &pose,
                &Action {
                    direction: Vector3::x(),
                    magnitude_m: 5.0,
                },
                0,
            )
            .expect("finite");
        assert!((next.position - Point3::new(0.0, 5.0, 10.0)).norm() < 1e-12);
        // Left while facing +y moves along -x and turns to face -x.
        let next = cfg
            .next_pose(
                &pose,
                &Action {
                    direction: Vector3::y(),
                    magnitude_m: 50.0,
                },
                0,
            )
            .expect("finite");
        assert!(
            (next.position - Point3::new(-10.0, 0.0, 10.0)).norm() < 1e-12,
            "clamped to 10 m"
        );
        assert!((next.yaw_rad - std::f64::consts::PI).abs() < 1e-12);
        // Straight down is clamped at the minimum altitude and keeps the yaw.
        let next = cfg
            .next_pose(
                &pose,
                &Action {
                    direction: -Vector3::z(),
                    magnitude_m: 9.0,
                },
                0,
            )
            .expect("finite");
        assert_eq!(next.position.z, 2.0);
        assert_eq!(next.yaw_rad, FRAC_PI_2);
        // A climb drifting 0.3 m sideways keeps the heading; 0.6 m turns it.
        for (side, turns) in [(0.3, false), (0.6, true)] {
            let next = cfg
                .next_pose(
                    &pose,
                    &Action {
                        direction: Vector3::new(0.0, side, 5.0),
                        magnitude_m: (side * side + 25.0_f64).sqrt(),
                    },
                    0,
                )
                .expect("finite");
            assert_eq!(next.yaw_rad != FRAC_PI_2, turns, "{side} m sideways");
        }
        assert_eq!(heading_after(1.0, &Vector3::new(0.5, 0.0, 3.0)), 1.0);
        assert_eq!(
            heading_after(1.0, &Vector3::new(0.0, -0.51, 0.0)),
            -FRAC_PI_2
        );
    }

    #[test]
    fn stop_and_bad_actions() {
        let cfg = UavConfig::default();
        assert!(cfg.is_stop(&Action::STOP));
        assert!(!cfg.is_stop(&Action {
            direction: Vector3::x(),
            magnitude_m: 1.0
        }));
        let pose = Pose {
            position: Point3::new(0.0, 0.0, 10.0),
            yaw_rad: 0.0,
        };
        let bad = Action {
            direction: Vector3::new(f64::NAN, 0.0, 0.0),
            magnitude_m: 1.0,
        };
        assert!(matches!(
            cfg.next_pose(&pose, &bad, 7),
            Err(SimError::NonFiniteAction { step: 7, .. })
        ));
        assert!(
            UavConfig {
                min_altitude_m: 200.0,
                ..UavConfig::default()
            }
            .validate()
            .is_err()
        );
    }
}
