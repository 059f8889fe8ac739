//! The rare states of a demonstration, which training draws more often and
//! the open-loop diagnostics score apart: turn states (the first heading,
//! corners, the start of the glide), detour states (a label that leaves
//! the bearing to the target: a street, a way around a building) and near
//! states (a surface close beside the UAV at its cruise) and glide states
//! (the descent onto the target).

use forefly_agent::{CLEARANCE_HEADINGS, CLEARANCE_REACH_M, EpisodeView, rotate_yaw};
use forefly_data::Sample;
use forefly_sim::UavConfig;

/// A labelled direction that turns more than this from the previous
/// state's (degrees) is a turn state of [`crate::OpenLoop`].
pub const TURN_DEG: f64 = 15.0;

/// A label further than this from the bearing to the target (degrees,
/// horizontal) is a detour state ([`crate::TrainSet::with_detours_repeated`]).
pub const DETOUR_DEG: f64 = 30.0;

/// Closer to the target than this (metres, horizontal), no state is a
/// detour: the approach and the glide onto the target.
pub const DETOUR_FROM_M: f64 = 20.0;

/// A state whose level clearance ([`forefly_agent::ClearanceSensor`]) is
/// under this along some heading (metres) is a near state
/// ([`crate::TrainSet::with_near_repeated`]).
pub const NEAR_M: f64 = 10.0;

/// ...while its clearance straight down is over this (metres): the cruise
/// past a building, not the landing among the objects.
pub const NEAR_ABOVE_M: f64 = 10.0;

/// A label whose unit direction points down by more than this (its
/// vertical component below minus this) is a glide state
/// ([`crate::TrainSet::with_glides_repeated`]): about 24 degrees below the
/// horizon, where the expert's glide is 30 (2.3 m down for 4.0 m on).
pub const GLIDE_DOWN: f64 = 0.4;

pub(crate) fn angle_deg(a: [f64; 3], b: [f64; 3]) -> f64 {
    let dot = a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let n = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
        * (b[0] * b[0] + b[1] * b[1] + b[2] * b[2]).sqrt();
    (dot / n.max(1e-12)).clamp(-1.0, 1.0).acos().to_degrees()
}

/// Whether each of an episode's samples (one per state, in order) is a turn
/// state: its label moves and turns more than [`TURN_DEG`] from the
/// previous state's, compared in the world frame.
pub(crate) fn turn_states(view: &EpisodeView<'_>, samples: &[Sample]) -> Vec<bool> {
    let stop_below = UavConfig::default().stop_below_m;
    let world: Vec<[f64; 3]> = samples
        .iter()
        .map(|s| rotate_yaw(s.action.direction, view.yaws[s.t]))
        .collect();
    samples
        .iter()
        .enumerate()
        .map(|(k, s)| {
            k > 0
                && s.action.magnitude_m >= stop_below
                && angle_deg(world[k], world[k - 1]) > TURN_DEG
        })
        .collect()
}

/// Whether each of an episode's samples is a detour state: its label moves
/// horizontally (at least half of its direction) more than [`DETOUR_DEG`]
/// away from the horizontal bearing to the target, while the target is more
/// than [`DETOUR_FROM_M`] away (the landing approach is not a detour). The
/// states where the expert's route leaves the start-to-target bearing (a
/// street, a way around a building): "fly the bearing" is wrong exactly
/// there, and in closed loop the learned policy collides mostly by cutting
/// back to the bearing where the expert went around (docs/history/07-collisions-and-detour-states.md).
pub(crate) fn detour_states(view: &EpisodeView<'_>, samples: &[Sample]) -> Vec<bool> {
    let stop_below = UavConfig::default().stop_below_m;
    samples
        .iter()
        .map(|s| {
            let d = rotate_yaw(s.action.direction, view.yaws[s.t]);
            let p = view.positions[s.t];
            let to = [view.target[0] - p[0], view.target[1] - p[1], 0.0];
            s.action.magnitude_m >= stop_below
                && d[0].hypot(d[1]) >= 0.5
                && to[0].hypot(to[1]) > DETOUR_FROM_M
                && angle_deg([d[0], d[1], 0.0], to) > DETOUR_DEG
        })
        .collect()
}

/// Whether each of an episode's samples is a near state: its depth views
/// measure under [`NEAR_M`] of clearance along some level heading and over
/// [`NEAR_ABOVE_M`] below (none for features without clearance): the
/// states where the expert's label keeps the UAV off a wall it is passing
/// or heading at, about one in six of the default run's (3,850 of its
/// 23,770 demonstrated and perturbed states, seed 0;
/// docs/history/46-clearance-from-the-depth-views.md), counting only
/// states at least `from_m` metres (horizontally) from the target: with 60
/// the approach and the glide among the target's distractors are left out.
pub(crate) fn near_states(view: &EpisodeView<'_>, samples: &[Sample], from_m: f64) -> Vec<bool> {
    samples
        .iter()
        .map(|s| {
            let p = view.positions[s.t];
            let far = (view.target[0] - p[0]).hypot(view.target[1] - p[1]) >= from_m;
            far && view.features.clearance(s.t).is_some_and(|c| {
                let level = c[..CLEARANCE_HEADINGS]
                    .iter()
                    .fold(f32::INFINITY, |a, &b| a.min(b));
                f64::from(level) * CLEARANCE_REACH_M < NEAR_M
                    && f64::from(c[CLEARANCE_HEADINGS]) * CLEARANCE_REACH_M > NEAR_ABOVE_M
            })
        })
        .collect()
}

/// Whether each of an episode's samples is a glide state: its label moves
/// and points down more steeply than [`GLIDE_DOWN`] (the vertical part of
/// the unit direction, metres per metre, the same in the body and the world
/// frame). The expert descends only in its glide onto the target, about
/// seven states of 50. Every trained network glides at about three
/// quarters of the expert's slope; drawing these states four times did not
/// steepen it and made the network descend where it should not
/// (docs/history/47-the-glide.md).
pub(crate) fn glide_states(_view: &EpisodeView<'_>, samples: &[Sample]) -> Vec<bool> {
    let stop_below = UavConfig::default().stop_below_m;
    samples
        .iter()
        .map(|s| {
            let d = s.action.direction;
            let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            s.action.magnitude_m >= stop_below && n > 0.0 && d[2] / n < -GLIDE_DOWN
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use forefly_agent::{CLEARANCE_VALUES, EpisodeFeatures};
    use forefly_data::ActionLabel;

    /// One sample per label, at states `0..labels.len()`.
    fn samples_of(labels: &[ActionLabel]) -> Vec<Sample> {
        labels
            .iter()
            .enumerate()
            .map(|(t, &action)| Sample {
                t,
                recent: Vec::new(),
                route: Vec::new(),
                proximal_target: None,
                route_target: None,
                kappa: None,
                action,
            })
            .collect()
    }

    /// An episode whose every state is at the cruise (30 m up), facing
    /// east, 100 m from the target (horizontally).
    fn at_cruise<'a>(
        positions: &'a [[f64; 3]],
        yaws: &'a [f64],
        features: &'a EpisodeFeatures,
    ) -> EpisodeView<'a> {
        EpisodeView {
            tokens: &[],
            positions,
            yaws,
            target: [100.0, 0.0, 0.0],
            features,
            phrase: None,
        }
    }

    #[test]
    fn near_states_are_close_beside_a_surface_and_high_above_the_ground() {
        // Four states: open; a wall 6 m off one heading at the cruise; the
        // same wall 3 m above the ground (the landing); a wall 15 m off.
        let state = |level_m: f64, down_m: f64| {
            let mut c = vec![1.0f32; CLEARANCE_VALUES];
            c[5] = (level_m / CLEARANCE_REACH_M) as f32;
            c[CLEARANCE_HEADINGS] = (down_m / CLEARANCE_REACH_M) as f32;
            c
        };
        let clearance: Vec<f32> = [(30.0, 28.0), (6.0, 28.0), (6.0, 3.0), (15.0, 28.0)]
            .iter()
            .flat_map(|&(l, d)| state(l, d))
            .collect();
        let features = EpisodeFeatures::from_values(4, 1, vec![0.0; 4 * 5 * 17])
            .expect("valid")
            .with_clearance(clearance)
            .expect("clearance");
        let positions = [[0.0, 0.0, 30.0]; 4];
        let yaws = [0.0; 4];
        let view = at_cruise(&positions, &yaws, &features);
        let samples = samples_of(&[ActionLabel::STOP; 4]);
        assert_eq!(
            near_states(&view, &samples, 0.0),
            [false, true, false, false]
        );
        // 100 m from the target: a near state from 100 m on, none from 100.5.
        assert_eq!(
            near_states(&view, &samples, 100.0),
            [false, true, false, false]
        );
        assert_eq!(near_states(&view, &samples, 100.5), [false; 4]);
        // Features without clearance have no near state.
        let bare = EpisodeFeatures::from_values(4, 1, vec![0.0; 4 * 5 * 17]).expect("valid");
        let view = EpisodeView {
            features: &bare,
            ..view
        };
        assert_eq!(near_states(&view, &samples, 0.0), [false; 4]);
    }

    #[test]
    fn glide_states_point_steeply_down_and_move() {
        let label = |d: [f64; 3], m: f64| ActionLabel {
            direction: d,
            magnitude_m: m,
        };
        // The cruise, a glide (4 m on, 3 m down), a shallow descent (a
        // vertical part of 0.2), a vertical drop, the climb, the stop.
        let labels = [
            label([1.0, 0.0, 0.0], 5.0),
            label([0.8, 0.0, -0.6], 5.0),
            label([1.0, 0.0, -0.2], 5.0),
            label([0.0, 0.0, -2.0], 4.0),
            label([0.0, 0.0, 1.0], 5.0),
            ActionLabel::STOP,
        ];
        let samples = samples_of(&labels);
        let features = EpisodeFeatures::from_values(6, 1, vec![0.0; 6 * 5 * 17]).expect("valid");
        let positions = [[0.0, 0.0, 30.0]; 6];
        let yaws = [0.0; 6];
        let view = at_cruise(&positions, &yaws, &features);
        assert_eq!(
            glide_states(&view, &samples),
            [false, true, false, true, false, false]
        );
    }
}
