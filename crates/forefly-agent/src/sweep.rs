//! The sphere sweep both depth readers share: the reflex (`--reflex depth`)
//! and the clearance entries of the guidance token measure free space
//! with the same arithmetic.

use nalgebra::Vector3;

/// Kept between the UAV's body and a surface already inside its
/// clearance, metres.
pub(crate) const BODY_MARGIN_M: f64 = 0.25;

/// How far (metres, at most `reach_m`) a sphere of radius `rho_m` moves
/// from the origin along the unit `direction` before it touches one of
/// `points` (metres, the UAV's body frame). Only what the move approaches
/// counts: a point behind or abeam does not block moving away from it; a
/// point already inside `rho_m` blocks only a move that would bring it
/// within `body_m` (the UAV's body and a margin).
pub(crate) fn sweep_free_m(
    points: impl IntoIterator<Item = Vector3<f64>>,
    direction: &Vector3<f64>,
    reach_m: f64,
    rho_m: f64,
    body_m: f64,
) -> f64 {
    let mut free = reach_m;
    for p in points {
        let t = p.dot(direction);
        if t <= 0.0 || t > free + rho_m {
            continue;
        }
        let r = if p.norm() < rho_m { body_m } else { rho_m };
        let perp2 = (p.norm_squared() - t * t).max(0.0);
        if perp2 < r * r {
            free = free.min((t - (r * r - perp2).sqrt()).max(0.0));
        }
    }
    free
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_point_ahead_stops_the_sphere_its_radius_short() {
        let x = Vector3::x();
        let free = sweep_free_m([Vector3::new(10.0, 0.0, 0.0)], &x, 30.0, 2.0, 0.5);
        assert_eq!(free, 8.0);
        // 1 m off the line: the sphere meets it sqrt(2^2 - 1^2) m short.
        let free = sweep_free_m([Vector3::new(10.0, 1.0, 0.0)], &x, 30.0, 2.0, 0.5);
        assert!((free - (10.0 - 3.0_f64.sqrt())).abs() < 1e-12);
    }

    #[test]
    fn points_behind_abeam_or_beyond_reach_leave_the_move_free() {
        let x = Vector3::x();
        let points = [
            Vector3::new(-5.0, 0.0, 0.0),
            Vector3::new(10.0, 2.5, 0.0),
            Vector3::new(40.0, 0.0, 0.0),
        ];
        assert_eq!(sweep_free_m(points, &x, 30.0, 2.0, 0.5), 30.0);
        assert_eq!(sweep_free_m(std::iter::empty(), &x, 30.0, 2.0, 0.5), 30.0);
    }

    #[test]
    fn a_point_inside_the_sphere_blocks_only_what_brings_it_to_the_body() {
        let x = Vector3::x();
        // 1 m ahead, inside rho (2 m): the body (0.5 m) may still close 0.5 m.
        let ahead = sweep_free_m([Vector3::new(1.0, 0.0, 0.0)], &x, 30.0, 2.0, 0.5);
        assert_eq!(ahead, 0.5);
        // 1 m aside, inside rho but beyond the body: flying on is free.
        let aside = sweep_free_m([Vector3::new(0.1, 1.0, 0.0)], &x, 30.0, 2.0, 0.5);
        assert_eq!(aside, 30.0);
    }
}
