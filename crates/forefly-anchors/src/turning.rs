//! Turning angles and turning anchors (Sec. 3.3, eq. for `alpha_i`).
//!
//! ```text
//! v_i     = (p_i - p_{i-1}) / |p_i - p_{i-1}|
//! alpha_i = arccos(clip(v_i . v_{i+1}, -1, 1))        (radians)
//! ```
//! `alpha_i` is defined only when both displacements are strictly longer than
//! `min_displacement_m`; otherwise state `i` is not a turn.

use nalgebra::Point3;

use crate::config::Thresholds;
use crate::step::Step;

/// Turning angle at the middle state of `prev -> at -> next`, in radians in
/// `[0, pi]`, or `None` when either displacement is no longer than
/// `min_displacement_m` (metres).
pub fn turning_angle(
    prev: &Point3<f64>,
    at: &Point3<f64>,
    next: &Point3<f64>,
    min_displacement_m: f64,
) -> Option<f64> {
    angle_between_steps(
        &Step::between(prev, at),
        &Step::between(at, next),
        min_displacement_m,
    )
}

/// `alpha` between the step into a state and the step out of it.
#[inline]
pub(crate) fn angle_between_steps(into: &Step, out: &Step, min_displacement_m: f64) -> Option<f64> {
    if !(into.length_m > min_displacement_m && out.length_m > min_displacement_m) {
        return None;
    }
    let a = into.direction();
    let b = out.direction();
    let dot = a.x * b.x + a.y * b.y + a.z * b.z;
    Some(dot.clamp(-1.0, 1.0).acos())
}

/// Whether the state between `into` and `out` is a turning anchor
/// (`alpha >= tau_p`).
#[inline]
pub(crate) fn is_turn(into: &Step, out: &Step, th: &Thresholds) -> bool {
    angle_between_steps(into, out, th.min_displacement_m)
        .is_some_and(|alpha| alpha >= th.turn_threshold_rad)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

    fn p(x: f64, y: f64, z: f64) -> Point3<f64> {
        Point3::new(x, y, z)
    }

    #[test]
    fn right_angle_straight_and_reversal() {
        let o = p(0.0, 0.0, 0.0);
        assert_eq!(
            turning_angle(&o, &p(1.0, 0.0, 0.0), &p(1.0, 1.0, 0.0), 0.0),
            Some(FRAC_PI_2)
        );
        assert_eq!(
            turning_angle(&o, &p(1.0, 0.0, 0.0), &p(2.0, 0.0, 0.0), 0.0),
            Some(0.0)
        );
        assert_eq!(
            turning_angle(&o, &p(1.0, 0.0, 0.0), &p(0.0, 0.0, 0.0), 0.0),
            Some(PI)
        );
        let a = turning_angle(&o, &p(1.0, 0.0, 0.0), &p(2.0, 1.0, 0.0), 0.0).expect("defined");
        assert!((a - FRAC_PI_4).abs() < 1e-15);
    }

    #[test]
    fn undefined_on_hover_or_short_steps() {
        let o = p(0.0, 0.0, 0.0);
        assert_eq!(turning_angle(&o, &o, &p(1.0, 0.0, 0.0), 0.0), None);
        assert_eq!(
            turning_angle(&o, &p(1.0, 0.0, 0.0), &p(1.0, 0.0, 0.0), 0.0),
            None
        );
        // Both steps are 1 m: defined for a 0.5 m minimum, not for a 1 m one.
        assert!(turning_angle(&o, &p(1.0, 0.0, 0.0), &p(1.0, 1.0, 0.0), 0.5).is_some());
        assert_eq!(
            turning_angle(&o, &p(1.0, 0.0, 0.0), &p(1.0, 1.0, 0.0), 1.0),
            None
        );
    }
}
