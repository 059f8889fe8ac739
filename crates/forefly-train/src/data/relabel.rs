//! DAgger's labels (the paper's TravelUAV-DA baseline): the states a
//! closed-loop flight visited, each labelled with the expert's action from
//! there, and the helpers the perturbed (DART) flights share with it.

use forefly_agent::Rollout;
use forefly_data::{ActionLabel, SampleConfig};
use forefly_sim::{Action, Expert, Pose, SimEnv};

use crate::data::demo::Demo;
use crate::data::phrase::spec_phrase;
use crate::error::{Result, TrainError};

/// DAgger (the paper's TravelUAV-DA baseline): the states `rollout` visited,
/// each labelled with the expert's action from there (re-planned from that
/// pose to the episode's goal). The corrected episode ends at the first state
/// farther than `max_deviation_m` (horizontally) from the ground-truth route,
/// where the way back cannot be read from what the agent sees, or that the
/// planner cannot route from (inside an obstacle's clearance, say), and,
/// where `target_margin_m` is above 0, at the first state horizontally
/// closer than that to the target (metres: the stops and the search among
/// the target's distractors keep the expert's demonstrations only); the
/// count kept is `demo.samples.len()`.
pub fn corrected_demo(
    rollout: &Rollout,
    env: &mut SimEnv,
    sample: &SampleConfig,
    max_deviation_m: f64,
    target_margin_m: f64,
) -> Result<Demo> {
    let world = env.world(&rollout.spec)?;
    let goal = rollout
        .spec
        .gt_path
        .last()
        .copied()
        .unwrap_or(rollout.spec.target.position);
    let expert = Expert::new(&world.city, &world.occupancy, &goal, &world.planner)?;
    let target = rollout.spec.target.position;
    let mut labels = Vec::with_capacity(rollout.poses.len());
    for p in &rollout.poses {
        if route_deviation_m(&rollout.spec.gt_path, p.position) > max_deviation_m
            || within_m(p.position, target, target_margin_m)
        {
            break;
        }
        let pose = Pose {
            position: p.point(),
            yaw_rad: p.yaw_rad,
        };
        let Ok(a) = expert.action(&pose) else {
            break;
        };
        labels.push(expert_label(&a));
    }
    let kept = labels.len();
    if kept == 0 {
        return Err(TrainError::Mismatch {
            episode: rollout.spec.id.clone(),
            what: "states the expert can label",
            expected: rollout.poses.len(),
            got: 0,
        });
    }
    let features = rollout.features.truncated(kept);
    Demo::corrected(
        &format!("{}-dagger", rollout.spec.id),
        rollout.tokens.clone(),
        &rollout.poses[..kept],
        point(rollout.spec.target.position),
        features,
        &labels,
        sample,
    )
    .map(|d| d.with_phrase(spec_phrase(&rollout.spec)))
}

/// The label of an expert action: its unit body-frame direction and
/// magnitude, or the stop.
pub(crate) fn expert_label(a: &Action) -> ActionLabel {
    let m = a.direction.norm();
    if a.magnitude_m > 0.0 && m > 0.0 {
        let d = a.direction / m;
        ActionLabel {
            direction: [d.x, d.y, d.z],
            magnitude_m: a.magnitude_m,
        }
    } else {
        ActionLabel::STOP
    }
}

/// Whether `p` is horizontally closer than `margin_m` (metres, 0: never) to
/// `target`.
fn within_m(p: [f64; 3], target: nalgebra::Point3<f64>, margin_m: f64) -> bool {
    margin_m > 0.0 && (p[0] - target.x).hypot(p[1] - target.y) < margin_m
}

fn point(p: nalgebra::Point3<f64>) -> [f64; 3] {
    [p.x, p.y, p.z]
}

/// Horizontal distance (metres) from `p` to the polyline `path`.
pub(crate) fn route_deviation_m(path: &[nalgebra::Point3<f64>], p: [f64; 3]) -> f64 {
    let q = nalgebra::Vector2::new(p[0], p[1]);
    let seg = |a: nalgebra::Vector2<f64>, b: nalgebra::Vector2<f64>| {
        let ab = b - a;
        let t = if ab.norm_squared() > 0.0 {
            ((q - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0)
        } else {
            0.0
        };
        (q - (a + ab * t)).norm()
    };
    match path {
        [] => f64::INFINITY,
        [a] => seg(a.xy().coords, a.xy().coords),
        _ => path
            .windows(2)
            .map(|w| seg(w[0].xy().coords, w[1].xy().coords))
            .fold(f64::INFINITY, f64::min),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    #[test]
    fn deviation_is_the_horizontal_distance_to_the_route() {
        let path = [Point3::new(0.0, 0.0, 30.0), Point3::new(100.0, 0.0, 30.0)];
        assert_eq!(route_deviation_m(&path, [50.0, 7.0, 0.0]), 7.0);
        assert_eq!(route_deviation_m(&path, [-3.0, 4.0, 90.0]), 5.0);
        assert_eq!(route_deviation_m(&path[..1], [3.0, 4.0, 0.0]), 5.0);
        assert_eq!(route_deviation_m(&[], [3.0, 4.0, 0.0]), f64::INFINITY);
    }

    #[test]
    fn the_target_margin_is_horizontal_and_off_at_zero() {
        let target = Point3::new(10.0, 0.0, 1.0);
        assert!(within_m([10.0, 59.0, 30.0], target, 60.0));
        assert!(!within_m([10.0, 60.0, 1.0], target, 60.0));
        assert!(!within_m([10.0, 0.0, 1.0], target, 0.0));
    }
}
