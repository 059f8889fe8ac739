//! Open-loop diagnostics: the model's actions on demonstrations it was not
//! trained on, against the expert's labels. They say what a closed-loop
//! score cannot: whether the direction, the step length or the decision to
//! stop is what fails.

use burn::tensor::Device;
use forefly_agent::{BatchShape, EpisodeView, TargetPhrase, make_batch};
use forefly_data::{Dataset, SampleConfig};
use forefly_losses::Objective;
use forefly_metrics::Split;
use forefly_model::{ForeFly, InstructionTokenizer};
use forefly_sim::{HELD_OUT_TARGETS, SemanticClass, UavConfig};
use serde::{Deserialize, Serialize};

use crate::data::demo::Demo;
use crate::data::phrase::answer_words;
use crate::data::rare::{angle_deg, turn_states};
use crate::data::recorded::recorded_demo;
use crate::error::{Result, TrainError};
use crate::observer::Observer;

/// Open-loop figures over every sample of a set of demonstrations.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OpenLoop {
    /// Samples scored.
    pub samples: usize,
    /// Mean angle between predicted and labelled directions, degrees, over
    /// the samples whose label moves.
    pub direction_error_deg: f64,
    /// The same over the samples whose labelled direction turns more than
    /// [`crate::TURN_DEG`] from the previous state's (the first heading, corners,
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
    /// Of the states the grounding head (or the target probe) calls
    /// "target below" (logit > 0), the share where the target is in the
    /// down camera's view (1 when it calls none; 0 without either).
    #[serde(default)]
    pub target_precision: f64,
    /// Of the states with the target in the down camera's view, the share
    /// the grounding head (or the probe) calls (0 without either).
    #[serde(default)]
    pub target_recall: f64,
    /// Of the samples whose target's class and colour are known, the share
    /// where the grounding head reads both from the instruction (its most
    /// likely class and colour; 0 without the head).
    #[serde(default)]
    pub phrase_accuracy: f64,
    /// The same class reading on the demonstrations' instructions with the
    /// target's class word (its last one: the target's phrase) swapped for
    /// each class never a target in training ([`forefly_sim::HELD_OUT_TARGETS`]):
    /// the share read as the swapped-in class. The unseen_object split's
    /// reading, measured without its episodes (0 without the head).
    #[serde(default)]
    pub unseen_class_accuracy: f64,
}

/// Row `i`'s most likely entry of `[_, width]` row-major `values`.
fn argmax_row(values: &[f32], width: usize, i: usize) -> Option<usize> {
    let row = values.get(i * width..(i + 1) * width)?;
    (0..width).max_by(|&a, &b| row[a].total_cmp(&row[b]))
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
    for d in demos {
        shape.check(&d.view(), &d.id)?;
    }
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
    // Grounding head: calls, targets below, calls on a target.
    let (mut called, mut below, mut found) = (0usize, 0usize, 0usize);
    let has_head = model.grounding.is_some();
    let has_logit = has_head || model.target_probe.is_some();
    let (mut known, mut read) = (0usize, 0usize);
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
        if let (Some(logit), Some(label)) = (&outputs.target_logit, &outputs.target_below) {
            let (logit, label) = (host(logit.clone())?, host(label.clone())?);
            for (z, y) in logit.iter().zip(&label) {
                let (call, truth) = (*z > 0.0, *y > 0.5);
                called += usize::from(call);
                below += usize::from(truth);
                found += usize::from(call && truth);
            }
        }
        if let (Some(zc), Some(zk), Some(c), Some(k)) = (
            &outputs.class_logits,
            &outputs.colour_logits,
            &outputs.target_class,
            &outputs.target_colour,
        ) {
            let (wc, wk) = (zc.dims()[1], zk.dims()[1]);
            let (zc, zk, c, k) = (
                host(zc.clone())?,
                host(zk.clone())?,
                host(c.clone())?,
                host(k.clone())?,
            );
            for i in 0..part.len() {
                let (want_c, want_k) = (argmax_row(&c, wc, i), argmax_row(&k, wk, i));
                if c[i * wc..(i + 1) * wc].iter().any(|&v| v > 0.5) {
                    known += 1;
                    read += usize::from(
                        argmax_row(&zc, wc, i) == want_c && argmax_row(&zk, wk, i) == want_k,
                    );
                }
            }
        }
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
        target_precision: if has_logit { ratio(found, called) } else { 0.0 },
        target_recall: if has_logit { ratio(found, below) } else { 0.0 },
        phrase_accuracy: if has_head { ratio(read, known) } else { 0.0 },
        unseen_class_accuracy: if has_head {
            unseen_class_reading(model, demos, shape, device)?
        } else {
            0.0
        },
    })
}

/// [`OpenLoop::unseen_class_accuracy`]: one state of each demonstration
/// whose target's class is known, its instruction's target class word
/// swapped for each held-out class's.
fn unseen_class_reading(
    model: &ForeFly,
    demos: &[Demo],
    shape: BatchShape,
    device: &Device,
) -> Result<f64> {
    let (words, _) = answer_words(&InstructionTokenizer::builtin()?)?;
    let unseen: Vec<usize> = HELD_OUT_TARGETS
        .iter()
        .filter_map(|c| SemanticClass::LANDMARKS.iter().position(|l| l == c))
        .collect();
    let mut swapped: Vec<(Vec<u32>, TargetPhrase, usize)> = Vec::new();
    for (d, demo) in demos.iter().enumerate() {
        let Some(phrase) = demo.phrase else { continue };
        let Some(at) = demo
            .tokens
            .iter()
            .rposition(|&t| Some(&t) == words.get(phrase.class))
        else {
            continue;
        };
        for &class in &unseen {
            let mut tokens = demo.tokens.clone();
            tokens[at] = words[class];
            swapped.push((tokens, TargetPhrase { class, ..phrase }, d));
        }
    }
    let mut read = 0usize;
    for part in swapped.chunks(64) {
        let items: Vec<_> = part
            .iter()
            .filter_map(|(tokens, phrase, d)| {
                let demo = &demos[*d];
                let view = EpisodeView {
                    tokens,
                    phrase: Some(*phrase),
                    ..demo.view()
                };
                demo.samples.first().map(|s| (view, s))
            })
            .collect();
        let outputs = make_batch(&items, &model.trajectory, shape, device).forward(model);
        let Some(zc) = &outputs.class_logits else {
            return Ok(0.0);
        };
        let width = zc.dims()[1];
        let zc = host(zc.clone())?;
        read += items
            .iter()
            .enumerate()
            .filter(|(i, (view, _))| argmax_row(&zc, width, *i) == view.phrase.map(|p| p.class))
            .count();
    }
    Ok(if swapped.is_empty() {
        1.0
    } else {
        read as f64 / swapped.len() as f64
    })
}

/// Open-loop figures of `model` (plain device) on the episodes `indices` of
/// `dataset`, per split (in [`Split::ALL`] order, splits without episodes
/// left out) and over all of them (`"all"`). Each episode is read, encoded
/// with the model's own `ψ` and scored; its frames are dropped before the next.
pub fn evaluate_recorded(
    model: &ForeFly,
    tokenizer: &InstructionTokenizer,
    dataset: &Dataset,
    indices: &[usize],
    device: &Device,
    observer: &dyn Observer,
) -> Result<Vec<(String, OpenLoop)>> {
    let sample = SampleConfig::default();
    let mut by_split: Vec<(Split, Vec<Demo>)> =
        Split::ALL.iter().map(|&s| (s, Vec::new())).collect();
    observer.task("open loop", indices.len(), 0);
    for &i in indices {
        let ep = dataset.read(i)?;
        let demo = recorded_demo(&ep, &model.visual, tokenizer, device, &sample)?;
        let split = ep.split();
        if let Some((_, demos)) = by_split.iter_mut().find(|(s, _)| *s == split) {
            demos.push(demo);
        }
        observer.advance(None);
    }
    observer.task_done();
    let mut out = Vec::new();
    for (split, demos) in &by_split {
        if !demos.is_empty() {
            out.push((
                split.as_str().to_owned(),
                open_loop(model, demos, device, 64)?,
            ));
        }
    }
    let all: Vec<Demo> = by_split.into_iter().flat_map(|(_, d)| d).collect();
    out.push(("all".to_owned(), open_loop(model, &all, device, 64)?));
    Ok(out)
}
