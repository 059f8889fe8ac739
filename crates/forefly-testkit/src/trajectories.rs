//! Deterministic trajectory generators (positions in metres).

use nalgebra::Point3;

use crate::rng::SplitMix64;

/// A walk on the integer grid: each step moves `1..=max_step` metres along one
/// axis (mostly in the horizontal plane), or hovers with probability
/// `hover_prob`. Distances are exact integers, so coverage ties are exact.
pub fn grid_walk(seed: u64, len: usize, max_step: u64, hover_prob: f64) -> Vec<Point3<f64>> {
    let mut rng = SplitMix64::new(seed);
    let mut p = Point3::new(0.0, 0.0, 10.0);
    let mut out = Vec::with_capacity(len);
    let mut axis = 0usize;
    let mut sign = 1.0;
    for _ in 0..len {
        out.push(p);
        if rng.next_f64() < hover_prob {
            continue;
        }
        if rng.next_f64() < 0.25 {
            axis = match rng.below(10) {
                0 => 2,
                r => (r % 2) as usize,
            };
            sign = if rng.next_u64() & 1 == 0 { 1.0 } else { -1.0 };
        }
        let n = (1 + rng.below(max_step.max(1))) as f64;
        p[axis] += sign * n;
    }
    out
}

/// A smooth flight: constant-ish speed `speed_m` per step with a slowly
/// drifting heading and occasional sharp turns; all values non-integer.
pub fn smooth_flight(seed: u64, len: usize, speed_m: f64) -> Vec<Point3<f64>> {
    let mut rng = SplitMix64::new(seed);
    let mut p = Point3::new(
        rng.next_f64() * 100.0,
        rng.next_f64() * 100.0,
        20.0 + rng.next_f64() * 30.0,
    );
    let mut heading = rng.next_f64() * std::f64::consts::TAU;
    let mut out = Vec::with_capacity(len);
    for _ in 0..len {
        out.push(p);
        heading += (rng.next_f64() - 0.5) * 0.2;
        if rng.next_f64() < 0.05 {
            heading += (rng.next_f64() - 0.5) * 3.0;
        }
        let v = speed_m * (0.5 + rng.next_f64());
        let climb = (rng.next_f64() - 0.5) * 0.3 * v;
        p += nalgebra::Vector3::new(v * heading.cos(), v * heading.sin(), climb);
    }
    out
}

/// A straight line along x with `step_m` metres per step.
pub fn straight(len: usize, step_m: f64) -> Vec<Point3<f64>> {
    (0..len)
        .map(|i| Point3::new(i as f64 * step_m, 0.0, 10.0))
        .collect()
}

/// A long city-like route: straight legs of `leg_steps` steps of `step_m`
/// metres, turning 90 degrees left or right between legs.
pub fn city_route(seed: u64, len: usize, leg_steps: usize, step_m: f64) -> Vec<Point3<f64>> {
    let mut rng = SplitMix64::new(seed);
    let mut p = Point3::new(0.0, 0.0, 30.0);
    let (mut dx, mut dy) = (1.0, 0.0);
    let mut out = Vec::with_capacity(len);
    for i in 0..len {
        out.push(p);
        if i > 0 && i % leg_steps.max(1) == 0 {
            (dx, dy) = if rng.next_u64() & 1 == 0 {
                (-dy, dx)
            } else {
                (dy, -dx)
            };
        }
        p += nalgebra::Vector3::new(dx * step_m, dy * step_m, 0.0);
    }
    out
}
