//! Open-loop diagnostics: the model's actions on demonstrations it was not
//! trained on, against the expert's labels. They say what a closed-loop
//! score cannot: whether the direction, the step length or the decision to
//! stop is what fails.

use burn::tensor::Device;
use forefly_model::ForeFly;
use forefly_sim::UavConfig;
use serde::{Deserialize, Serialize};

use crate::batch::{BatchShape, make_batch};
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
    /// Mean `|Δρ̂ - Δρ|`, metres, over every sample.
    pub magnitude_error_m: f64,
    /// Of the predicted stops (a magnitude below the UAV's stop threshold),
    /// the share at labelled stops (1 when none is predicted).
    pub stop_precision: f64,
    /// Of the labelled stops, the share predicted as stops.
    pub stop_recall: f64,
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
    let (mut angle_sum, mut moving, mut mag_sum) = (0.0, 0usize, 0.0);
    let (mut predicted, mut labelled, mut hits) = (0usize, 0usize, 0usize);
    for part in items.chunks(chunk.max(1)) {
        let batch = make_batch(part, &model.trajectory, shape, device);
        let action = model.forward(batch.input).action;
        let dir = host(action.direction)?;
        let mag = host(action.magnitude)?;
        for (k, (_, s)) in part.iter().enumerate() {
            let (want, got) = (&s.action, &dir[3 * k..3 * k + 3]);
            let got_mag = f64::from(mag[k]);
            mag_sum += (got_mag - want.magnitude_m).abs();
            let stop_label = want.magnitude_m < stop_below;
            let stop_pred = got_mag < stop_below;
            labelled += usize::from(stop_label);
            predicted += usize::from(stop_pred);
            hits += usize::from(stop_label && stop_pred);
            if !stop_label {
                let g = [f64::from(got[0]), f64::from(got[1]), f64::from(got[2])];
                let norm = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt().max(1e-12);
                let cos = (g[0] * want.direction[0]
                    + g[1] * want.direction[1]
                    + g[2] * want.direction[2])
                    / norm;
                angle_sum += cos.clamp(-1.0, 1.0).acos().to_degrees();
                moving += 1;
            }
        }
    }
    let ratio = |a: usize, b: usize| if b == 0 { 1.0 } else { a as f64 / b as f64 };
    Ok(OpenLoop {
        samples: items.len(),
        direction_error_deg: angle_sum / moving.max(1) as f64,
        magnitude_error_m: mag_sum / items.len().max(1) as f64,
        stop_precision: ratio(hits, predicted),
        stop_recall: ratio(hits, labelled),
    })
}
