//! The rare states of a demonstration, which training draws more often and
//! the open-loop diagnostics score apart: turn states (the first heading,
//! corners, the start of the glide) and detour states (a label that leaves
//! the bearing to the target: a street, a way around a building).

use forefly_agent::{EpisodeView, rotate_yaw};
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
