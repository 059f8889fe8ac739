//! Open-loop diagnostics: the model's actions on demonstrations it was not
//! trained on, against the expert's labels. They say what a closed-loop
//! score cannot: whether the direction, the step length or the decision to
//! stop is what fails.

use burn::tensor::Device;
use forefly_data::Sample;
use forefly_losses::Objective;
use forefly_model::ForeFly;
use forefly_sim::UavConfig;
use serde::{Deserialize, Serialize};

use crate::batch::{BatchShape, EpisodeView, make_batch};
use crate::demo::Demo;
use crate::error::{Result, TrainError};

/// Open-loop figures over every sample of a set of demonstrations.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OpenLoop {
    /// Samples scored.
    pub samples: usize,
    /// Mean angle between predicted and labelled directions, degrees, over
    /// the samples whose label moves.
    pub direction_error_deg: f64,
    /// The same over the samples whose labelled direction turns more than
    /// [`TURN_DEG`] from the previous state's (the first heading, corners,
    /// the start of the glide): the rare states a "carry on" policy misses.
    pub turn_direction_error_deg: f64,
    /// Samples of `turn_direction_error_deg`.
    pub turns: usize,
    /// Mean `|Δρ̂ - Δρ|`, metres, over every sample.
    pub magnitude_error_m: f64,
    /// Of the predicted stops (a magnitude below the UAV's stop threshold),
    /// the share at labelled stops (1 when none is predicted).
    pub stop_precision: f64,
    /// Of the labelled stops, the share predicted as stops.
    pub stop_recall: f64,
    /// Mean predicted magnitude at the labelled stops, metres (how far from
    /// stopping a missed stop is).
    pub stop_magnitude_m: f64,
    /// `L_W` (eq. `world_loss`, unweighted) over the samples with latent
    /// targets (0 when none has them: corrected DAgger states).
    #[serde(default)]
    pub world_loss: f64,
    /// `L_A` (unweighted) over every sample.
    #[serde(default)]
    pub action_loss: f64,
}

/// A labelled direction that turns more than this from the previous
/// state's (degrees) is a turn state of [`OpenLoop`].
pub const TURN_DEG: f64 = 15.0;

/// A label further than this from the bearing to the target (degrees,
/// horizontal) is a detour state ([`crate::TrainSet::with_detours_repeated`]).
pub const DETOUR_DEG: f64 = 30.0;

/// Closer to the target than this (metres, horizontal), no state is a
/// detour: the approach and the glide onto the target.
pub const DETOUR_FROM_M: f64 = 20.0;

fn angle_deg(a: [f64; 3], b: [f64; 3]) -> f64 {
    let dot = a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let n = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
        * (b[0] * b[0] + b[1] * b[1] + b[2] * b[2]).sqrt();
    (dot / n.max(1e-12)).clamp(-1.0, 1.0).acos().to_degrees()
}

fn host<const N: usize>(t: burn::tensor::Tensor<N>) -> Result<Vec<f32>> {
    t.into_data()
        .convert::<f32>()
        .try_to_vec()
        .map_err(|e| TrainError::Readback {
            what: "open-loop actions",
            reason: format!("{e:?}"),
        })
}

/// Whether each of an episode's samples (one per state, in order) is a turn
/// state: its label moves and turns more than [`TURN_DEG`] from the
/// previous state's, compared in the world frame.
pub(crate) fn turn_states(view: &EpisodeView<'_>, samples: &[Sample]) -> Vec<bool> {
    let stop_below = UavConfig::default().stop_below_m;
    let world: Vec<[f64; 3]> = samples
        .iter()
        .map(|s| crate::guidance::rotate_yaw(s.action.direction, view.yaws[s.t]))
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
/// back to the bearing where the expert went around (docs/results.md).
pub(crate) fn detour_states(view: &EpisodeView<'_>, samples: &[Sample]) -> Vec<bool> {
    let stop_below = UavConfig::default().stop_below_m;
    samples
        .iter()
        .map(|s| {
            let d = crate::guidance::rotate_yaw(s.action.direction, view.yaws[s.t]);
            let p = view.positions[s.t];
            let to = [view.target[0] - p[0], view.target[1] - p[1], 0.0];
            s.action.magnitude_m >= stop_below
                && d[0].hypot(d[1]) >= 0.5
                && to[0].hypot(to[1]) > DETOUR_FROM_M
                && angle_deg([d[0], d[1], 0.0], to) > DETOUR_DEG
        })
        .collect()
}

/// Scores `model` (plain device) on every sample of `demos`, `chunk`
/// samples per forward.
pub fn open_loop(
    model: &ForeFly,
    demos: &[Demo],
    device: &Device,
    chunk: usize,
) -> Result<OpenLoop> {
    let shape = BatchShape::for_model(model)?;
    let stop_below = UavConfig::default().stop_below_m;
    let items: Vec<_> = demos
        .iter()
        .flat_map(|d| d.samples.iter().map(move |s| (d.view(), s)))
        .collect();
    let turns_at: Vec<bool> = demos
        .iter()
        .flat_map(|d| turn_states(&d.view(), &d.samples))
        .collect();
    let objective = Objective::paper();
    let (mut world_sum, mut with_targets, mut action_sum) = (0.0, 0usize, 0.0);
    let (mut angle_sum, mut moving, mut mag_sum) = (0.0, 0usize, 0.0);
    let (mut turn_sum, mut turns, mut stop_mag) = (0.0, 0usize, 0.0);
    let (mut predicted, mut labelled, mut hits) = (0usize, 0usize, 0usize);
    let chunk = chunk.max(1);
    for (c, part) in items.chunks(chunk).enumerate() {
        let batch = make_batch(part, &model.trajectory, shape, device);
        // The labels in the frame the network predicts in, as it trained on them.
        let labels = host(batch.direction.clone())?;
        let targets = part
            .iter()
            .filter(|(_, s)| s.proximal_target.is_some())
            .count();
        let outputs = batch.forward(model);
        let dir = host(outputs.direction.clone())?;
        let mag = host(outputs.magnitude.clone())?;
        let (_, terms) = objective.forward(&outputs);
        for t in terms {
            let v = f64::from(host(t.value)?.first().copied().unwrap_or(f32::NAN));
            match t.name {
                "world" => world_sum += v * targets as f64,
                _ => action_sum += v * part.len() as f64,
            }
        }
        with_targets += targets;
        for (k, (_, s)) in part.iter().enumerate() {
            let turn = turns_at[c * chunk + k];
            let label = [labels[3 * k], labels[3 * k + 1], labels[3 * k + 2]].map(f64::from);
            let (want, got) = (&s.action, &dir[3 * k..3 * k + 3]);
            let got_mag = f64::from(mag[k]);
            mag_sum += (got_mag - want.magnitude_m).abs();
            let stop_label = want.magnitude_m < stop_below;
            let stop_pred = got_mag < stop_below;
            labelled += usize::from(stop_label);
            if stop_label {
                stop_mag += got_mag;
            }
            predicted += usize::from(stop_pred);
            hits += usize::from(stop_label && stop_pred);
            if !stop_label {
                let err = angle_deg([got[0], got[1], got[2]].map(f64::from), label);
                angle_sum += err;
                moving += 1;
                if turn {
                    turn_sum += err;
                    turns += 1;
                }
            }
        }
    }
    let ratio = |a: usize, b: usize| if b == 0 { 1.0 } else { a as f64 / b as f64 };
    Ok(OpenLoop {
        samples: items.len(),
        direction_error_deg: angle_sum / moving.max(1) as f64,
        turn_direction_error_deg: turn_sum / turns.max(1) as f64,
        turns,
        magnitude_error_m: mag_sum / items.len().max(1) as f64,
        stop_precision: ratio(hits, predicted),
        stop_recall: ratio(hits, labelled),
        stop_magnitude_m: stop_mag / labelled.max(1) as f64,
        world_loss: world_sum / with_targets.max(1) as f64,
        action_loss: action_sum / items.len().max(1) as f64,
    })
}
