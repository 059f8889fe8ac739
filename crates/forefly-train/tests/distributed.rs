//! Data-parallel training over several devices (docs/scale.md): replicas
//! with half the batch each repeat the losses of one replica with the whole
//! batch, on one CPU device and on two distinct devices (flex and ndarray,
//! so the gradients really move between devices before they are summed,
//! within the two backends' own difference measured in the same run);
//! the gradients gathered from the other device are the one-replica
//! gradients; a spread run stopped and continued repeats itself bit for bit.

mod common;

use burn::module::{Module, ModuleVisitor, Param, ParamId};
use burn::optim::GradientsParams;
use burn::tensor::{Device, Tensor};
use common::{FlightEpisode, SHAPE, flight, smooth_features, tiny};
use forefly_losses::{BatchCounts, Objective};
use forefly_model::ForeFly;
use forefly_train::{
    Devices, EpisodeFeatures, Schedule, Stage, StageConfig, StepLog, TrainError, TrainSet,
    make_batch, parallel_grads, replica_on, run_stage,
};

const STEPS: usize = 20;
const BATCH: usize = 16;

fn spread(names: &[&str]) -> Vec<Device> {
    let specs: Vec<_> = names.iter().map(|n| n.parse().expect(n)).collect();
    Devices::spread(&specs)
        .expect("cpu devices")
        .replica_devices
}

/// The losses of a `STEPS`-step stage at batch `BATCH` from `model` (on
/// `devices[0]`) with `replicas` replicas over `devices`, stopped after
/// `split_at` steps and continued when given.
fn losses(
    features: &EpisodeFeatures,
    model: ForeFly,
    devices: &[Device],
    replicas: usize,
    split_at: Option<usize>,
) -> Result<Vec<f64>, TrainError> {
    let episode = FlightEpisode::new();
    let set = TrainSet::new(vec![episode.view(features)], vec![episode.samples.clone()]);
    let config = StageConfig {
        schedule: Schedule {
            peak: 3e-3,
            warmup: 3,
            total: STEPS,
            min_ratio: 0.1,
        },
        batch: BATCH,
        grad_clip: 1.0,
        weight_decay: 0.01,
        seed: 5,
        replicas,
    };
    let objective = Objective::paper();
    let stage = Stage {
        set: &set,
        objective: &objective,
        config,
        shape: SHAPE,
    };
    let mut optim = config.optimizer();
    let mut out = Vec::new();
    let mut log = |_: &ForeFly, _: &burn::optim::ModuleOptimizer, l: &StepLog| {
        out.push(l.loss);
        Ok(())
    };
    let cut = split_at.unwrap_or(STEPS);
    let model = run_stage(model, &stage, &mut optim, 0..cut, devices, &mut log)?;
    run_stage(model, &stage, &mut optim, cut..STEPS, devices, &mut log)?;
    Ok(out)
}

/// Asserts `many` is within `tol` (relative, absolute below 1) of `one` at
/// every step.
fn assert_close(one: &[f64], many: &[f64], tol: f64, what: &str) {
    assert_eq!(one.len(), many.len());
    assert!(!one.is_empty());
    eprintln!("{what}: worst relative difference {:.2e}", worst(one, many));
    for (k, (a, b)) in one.iter().zip(many).enumerate() {
        assert!(
            (a - b).abs() <= tol * a.abs().max(1.0),
            "{what}, step {k}: {a} vs {b}"
        );
    }
}

#[test]
fn two_replicas_of_batch_8_repeat_one_replica_of_batch_16() {
    let features = smooth_features(flight().len(), 32);
    let flex = spread(&["flex"]);
    let model = tiny(&flex[0]);
    let one = losses(&features, model.clone(), &flex, 1, None).expect("train");
    let first = one[..5].iter().sum::<f64>() / 5.0;
    let last = one[STEPS - 5..].iter().sum::<f64>() / 5.0;
    assert!(last < first, "the stage trains: {first:.4} -> {last:.4}");
    let two = losses(&features, model, &spread(&["flex", "flex"]), 2, None).expect("train");
    assert_close(&one, &two, 1e-5, "flex,flex");
}

/// The worst relative difference (absolute below 1) between two runs.
fn worst(one: &[f64], many: &[f64]) -> f64 {
    one.iter()
        .zip(many)
        .map(|(a, b)| (a - b).abs() / a.abs().max(1.0))
        .fold(0.0, f64::max)
}

#[test]
fn replicas_on_two_distinct_devices_repeat_one_replica() {
    let features = smooth_features(flight().len(), 32);
    let flex = spread(&["flex"]);
    let model = tiny(&flex[0]);
    let one = losses(&features, model.clone(), &flex, 1, None).expect("train");
    let devices = spread(&["flex", "ndarray"]);
    assert_ne!(devices[0], devices[1]);
    let two = losses(&features, model.clone(), &devices, 2, None).expect("train");
    // flex's and ndarray's kernels round differently, and 20 steps of AdamW
    // amplify that by an amount that depends on the machine's kernels: 3.2e-4
    // between the spread run and flex alone on a CI machine, 3e-6 to 3.5e-5
    // here. So the bound is measured in the same run: `floor` is the whole
    // batch on ndarray alone against it on flex alone, and the spread run
    // must lie within twice that of each (over eight initialisations here
    // it lay within 0.3 to 0.75 of it). The first step, before any update,
    // is exact to 1e-5: the gather itself is exact (the test below compares
    // the gradients of one step).
    let nd = spread(&["ndarray"]);
    let alone = losses(&features, replica_on(&model, &nd[0]), &nd, 1, None).expect("train");
    let floor = worst(&one, &alone);
    eprintln!("flex alone vs ndarray alone: worst relative difference {floor:.2e}");
    let tol = (2.0 * floor).max(1e-5);
    assert_close(&one[..1], &two[..1], 1e-5, "flex,ndarray, first step");
    assert_close(&one, &two, tol, "flex,ndarray vs flex");
    assert_close(&alone, &two, tol, "flex,ndarray vs ndarray");
    // Stopped after 7 steps and continued (the resume of a run: the model
    // and the optimizer live on the main device only): the same losses.
    let again = losses(&features, model, &devices, 2, Some(7)).expect("train");
    assert_eq!(two, again);
}

#[test]
fn a_non_finite_loss_on_two_devices_stops_before_the_step() {
    let bad = common::nan_features(flight().len());
    let devices = spread(&["flex", "ndarray"]);
    match losses(&bad, tiny(&devices[0]), &devices, 2, None) {
        Err(TrainError::NonFiniteLoss { step, terms }) => {
            assert_eq!(step, 0);
            assert!(!terms.is_empty());
        }
        other => panic!("expected a non-finite loss, got {other:?}"),
    }
}

#[test]
fn a_replica_on_another_device_has_the_models_ids_flags_and_values() {
    let devices = spread(&["flex", "ndarray"]);
    let model = tiny(&devices[0]);
    let there = replica_on(&model, &devices[1]);
    assert_eq!(there.devices(), vec![devices[1].clone()]);
    let (a, b) = (common::params(&model), common::params(&there));
    assert_eq!(a.0.len(), b.0.len());
    assert!(a.0 == b.0, "ids, gradient flags or values differ");
}

/// Every trained parameter's gradient in `grads`, by parameter, in the
/// model's order.
struct Grads<'a>(&'a GradientsParams, Vec<(ParamId, Vec<f32>)>);

impl ModuleVisitor for Grads<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Some(g) = self.0.get::<D>(param.id) {
            let v = g
                .into_data()
                .convert::<f32>()
                .try_to_vec::<f32>()
                .expect("f32");
            self.1.push((param.id, v));
        }
    }
}

#[test]
fn gradients_gathered_from_another_device_are_that_devices_gradients_summed() {
    let features = smooth_features(flight().len(), 32);
    let episode = FlightEpisode::new();
    let view = episode.view(&features);
    let items: Vec<_> = episode
        .samples
        .iter()
        .take(BATCH)
        .map(|s| (view, s))
        .collect();
    let counts = |part: &[(forefly_train::EpisodeView<'_>, &forefly_data::Sample)]| BatchCounts {
        samples: part.len(),
        with_targets: part.iter().filter(|(_, s)| !s.is_terminal()).count(),
    };
    let whole = counts(&items);
    let halves: Vec<_> = items.chunks(BATCH / 2).collect();
    let objective = Objective::paper();
    let devices = spread(&["flex", "ndarray"]);
    let model = tiny(&devices[0]);
    // The gradients of `parts` (the k-th on `on[k]`) with `model` on `on[0]`.
    let grads_of = |model: &ForeFly, on: &[Device], parts: &[&[_]]| {
        let step = parallel_grads(model, on, parts.len(), |k, replica, device| {
            let b = make_batch(parts[k], &replica.trajectory, SHAPE, device);
            let out = b.forward(replica);
            let (loss, _) = objective.forward_part(&out, counts(parts[k]), whole);
            ((), GradientsParams::from_grads(loss.backward(), replica))
        })
        .expect("step");
        let mut v = Grads(&step.grads, Vec::new());
        model.visit(&mut v);
        v.1
    };
    // Each half alone on its own device, then both through the gather.
    let flex_half = grads_of(&model, &devices[..1], &halves[..1]);
    let there = replica_on(&model, &devices[1]);
    let ndarray_half = grads_of(&there, &devices[1..], &halves[1..]);
    let gathered = grads_of(&model, &devices, &halves);
    assert!(!gathered.is_empty());
    assert_eq!(
        gathered.len(),
        flex_half.len(),
        "a parameter's gradient is missing"
    );
    assert_eq!(gathered.len(), ndarray_half.len());
    for (((id, g), (id_a, a)), (id_b, b)) in gathered.iter().zip(&flex_half).zip(&ndarray_half) {
        assert!(id == id_a && id == id_b);
        for ((g, a), b) in g.iter().zip(a).zip(b) {
            assert_eq!(*g, a + b, "{id}");
        }
    }
    // The whole batch on one device: the same gradients up to the rounding
    // of flex's and ndarray's kernels. That rounding depends on the host's
    // kernels (a fixed 2e-4 of the largest gradient held here and failed on
    // a CI host at 9e-4), so the bound is measured in the same run: `floor`
    // is the whole batch on ndarray alone against it on flex alone, and the
    // gathered gradients (half of the batch on each) must lie within twice
    // that of each.
    let one = grads_of(&model, &devices[..1], &[&items[..]]);
    let nd_one = grads_of(&there, &devices[1..], &[&items[..]]);
    let scale = one
        .iter()
        .flat_map(|(_, v)| v.iter().map(|x| x.abs()))
        .fold(0.0f32, f32::max);
    assert!(scale > 0.0);
    let floor = worst_grad(&one, &nd_one);
    eprintln!(
        "flex alone vs ndarray alone: worst gradient difference {floor:.2e} (largest gradient {scale:.2e})"
    );
    let tol = (2.0 * floor).max(1e-5 * scale);
    for (whole, what) in [(&one, "flex alone"), (&nd_one, "ndarray alone")] {
        eprintln!(
            "gathered vs {what}: worst gradient difference {:.2e}",
            worst_grad(whole, &gathered)
        );
        for ((id, a), (_, b)) in whole.iter().zip(&gathered) {
            for (x, y) in a.iter().zip(b) {
                assert!(
                    (x - y).abs() <= tol,
                    "{id} ({what}): {x} vs {y}, bound {tol:.2e}"
                );
            }
        }
    }
}

/// The largest absolute difference between two sets of gradients (the same
/// parameters in the same order).
fn worst_grad(a: &[(ParamId, Vec<f32>)], b: &[(ParamId, Vec<f32>)]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .flat_map(|((id_a, x), (id_b, y))| {
            assert_eq!(id_a, id_b);
            x.iter().zip(y).map(|(x, y)| (x - y).abs())
        })
        .fold(0.0f32, f32::max)
}
