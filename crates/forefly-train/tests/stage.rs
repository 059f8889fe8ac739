//! The stage loop on the tiny preset: it fits a small set, a run continued
//! from step k repeats the uninterrupted run's losses exactly, and a
//! non-finite loss stops it before the step is applied.

mod common;

use common::{FlightEpisode, SHAPE, flight, smooth_features, tiny};
use forefly_data::{SampleConfig, build_samples};
use forefly_losses::Objective;
use forefly_model::{DeviceChoice, ForeFly};
use forefly_train::{
    EpisodeFeatures, EpisodeView, Schedule, Stage, StageConfig, StepLog, TrainError, TrainSet,
    run_stage,
};

fn stage(total: usize) -> StageConfig {
    StageConfig {
        schedule: Schedule {
            peak: 3e-3,
            warmup: 3,
            total,
            min_ratio: 0.1,
        },
        batch: 8,
        grad_clip: 1.0,
        weight_decay: 0.0,
        seed: 11,
        replicas: 1,
    }
}

fn device() -> burn::tensor::Device {
    DeviceChoice::Flex.device().expect("flex").autodiff()
}

/// The losses of a 40-step stage from `model` with `replicas`, run in one
/// go or stopped after `split_at` steps and continued.
fn losses(
    features: &EpisodeFeatures,
    model: ForeFly,
    split_at: Option<usize>,
    replicas: usize,
) -> Result<Vec<f64>, TrainError> {
    let device = device();
    let episode = FlightEpisode::new();
    let set = TrainSet::new(vec![episode.view(features)], vec![episode.samples.clone()]);
    let sc = StageConfig {
        replicas,
        ..stage(40)
    };
    let objective = Objective::paper();
    let mut optim = sc.optimizer();
    let mut out = Vec::new();
    let mut log = |_: &ForeFly, _: &burn::optim::ModuleOptimizer, l: &StepLog| {
        out.push(l.loss);
        Ok(())
    };
    let cut = split_at.unwrap_or(40);
    let model = run_stage(
        model,
        &Stage {
            set: &set,
            objective: &objective,
            config: sc,
            shape: SHAPE,
        },
        &mut optim,
        0..cut,
        std::slice::from_ref(&device),
        &mut log,
    )?;
    run_stage(
        model,
        &Stage {
            set: &set,
            objective: &objective,
            config: sc,
            shape: SHAPE,
        },
        &mut optim,
        cut..40,
        std::slice::from_ref(&device),
        &mut log,
    )?;
    Ok(out)
}

#[test]
fn a_stage_fits_a_small_set_and_a_continued_run_repeats_it() {
    let features = smooth_features(flight().len(), 32);
    // One initial model for both runs (the device's seeded generator is
    // shared with tests running in parallel).
    let model = tiny(&device());
    let all = losses(&features, model.clone(), None, 1).expect("train");
    assert_eq!(all.len(), 40);
    let mean = |s: &[f64]| s.iter().sum::<f64>() / s.len() as f64;
    let (first, last) = (mean(&all[..5]), mean(&all[35..]));
    assert!(last < 0.7 * first, "loss {first:.4} -> {last:.4}");
    // Stopping after step 17 and going on with the same model and optimizer
    // state gives the same 40 losses, bit for bit: batches are a function of
    // (seed, step) and nothing else carries over.
    let split = losses(&features, model, Some(17), 1).expect("train");
    assert_eq!(all, split);
}

#[test]
fn replicas_repeat_the_single_replica_losses() {
    let features = smooth_features(flight().len(), 32);
    let model = tiny(&device());
    let one = losses(&features, model.clone(), None, 1).expect("train");
    // Batch 8 over 2 replicas (4 + 4) and over 3 (3 + 3 + 2: the parts are
    // weighted by their share of each term's samples).
    for replicas in [2, 3] {
        let many = losses(&features, model.clone(), None, replicas).expect("train");
        for (k, (a, b)) in one.iter().zip(&many).take(20).enumerate() {
            assert!(
                (a - b).abs() <= 1e-5 * a.abs().max(1.0),
                "{replicas} replicas, step {k}: {a} vs {b}"
            );
        }
        // The sum is in part order: the same losses, bit for bit, however
        // the threads are scheduled, and after a resume.
        let again = losses(&features, model.clone(), Some(13), replicas).expect("train");
        assert_eq!(many, again, "{replicas} replicas");
    }
}

#[test]
fn a_non_finite_loss_stops_the_stage() {
    let bad = common::nan_features(flight().len());
    match losses(&bad, tiny(&device()), None, 1) {
        Err(TrainError::NonFiniteLoss { step, terms }) => {
            assert_eq!(step, 0);
            assert!(!terms.is_empty());
        }
        other => panic!("expected a non-finite loss, got {other:?}"),
    }
}

#[test]
fn repeated_stops_and_turns_are_drawn_that_many_times_per_epoch() {
    let poses = flight();
    let samples = build_samples("e", &poses, &SampleConfig::default()).expect("samples");
    let n = samples.len();
    let stop = n - 1;
    assert_eq!(samples[stop].action.magnitude_m, 0.0);
    assert!(samples[..stop].iter().all(|s| s.action.magnitude_m > 0.0));
    let features = smooth_features(n, common::D);
    let positions: Vec<[f64; 3]> = poses.iter().map(|p| p.position).collect();
    let yaws: Vec<f64> = poses.iter().map(|p| p.yaw_rad).collect();
    let ep = EpisodeView {
        tokens: &[5],
        positions: &positions,
        yaws: &yaws,
        target: [100.0, 0.0, 1.0],
        features: &features,
        phrase: None,
    };
    let once = TrainSet::new(vec![ep], vec![samples.clone()]);
    assert_eq!(once.len(), n);
    // The one turn state: at the corner (state 13), the first label north.
    let turned = TrainSet::new(vec![ep], vec![samples.clone()]).with_turns_repeated(4);
    assert_eq!(turned.len(), n + 3);
    let drawn: Vec<(usize, usize)> = (0..turned.len())
        .flat_map(|step| turned.batch_indices(3, step, 1))
        .collect();
    assert_eq!(drawn.iter().filter(|&&(_, k)| k == 13).count(), 4);
    assert_eq!(drawn.iter().filter(|&&(_, k)| k == 12).count(), 1);
    assert_eq!(
        TrainSet::new(vec![ep], vec![samples.clone()])
            .with_turns_repeated(1)
            .len(),
        n
    );
    // The detour states: the corner and every state north of it (the
    // target is east), but not the stop: 11, drawn 3 times each.
    let detoured = TrainSet::new(vec![ep], vec![samples.clone()]).with_detours_repeated(3);
    assert_eq!(detoured.len(), n + 2 * 11);
    let drawn: Vec<(usize, usize)> = (0..detoured.len())
        .flat_map(|step| detoured.batch_indices(3, step, 1))
        .collect();
    for k in 0..n {
        let expected = if (13..stop).contains(&k) { 3 } else { 1 };
        assert_eq!(
            drawn.iter().filter(|&&(_, j)| j == k).count(),
            expected,
            "state {k}"
        );
    }
    let set = TrainSet::new(vec![ep], vec![samples]).with_stops_repeated(8);
    assert_eq!(set.len(), n + 7);
    // One epoch (batch 1): every moving sample once, the stop 8 times.
    let drawn: Vec<(usize, usize)> = (0..set.len())
        .flat_map(|step| set.batch_indices(3, step, 1))
        .collect();
    assert_eq!(drawn.iter().filter(|&&(_, k)| k == stop).count(), 8);
    for k in 0..stop {
        assert_eq!(drawn.iter().filter(|&&(_, j)| j == k).count(), 1, "{k}");
    }
}

#[test]
fn a_replica_has_the_models_ids_values_and_frozen_parts() {
    let model = tiny(&device());
    let (a, b) = (
        common::params(&model),
        common::params(&forefly_train::replica(&model)),
    );
    assert_eq!(a.0.len(), b.0.len());
    assert!(a.0 == b.0, "ids, gradient flags or values differ");
    // The frozen visual encoder stays frozen, the rest trains.
    let frozen = a.0.iter().filter(|(_, g, _)| !g).count();
    assert!(
        frozen > 0 && frozen < a.0.len(),
        "{frozen} of {}",
        a.0.len()
    );
}
