//! The whole pipeline in process on the tiny preset: a run stopped by its
//! observer after a stage-2 checkpoint and resumed writes the same log as
//! the uninterrupted run, and lands the same model and weight average.

mod common;

use forefly_testkit::files::Scratch;

use common::{StopInStage2, log, tensors};
use forefly_model::DeviceChoice;
use forefly_train::{Devices, Phase, RunConfig, Silent, TrainError, train_and_evaluate};

fn temp(name: &str) -> Scratch {
    Scratch::fresh(&format!("pipeline-{name}"))
}

fn config() -> RunConfig {
    RunConfig {
        dagger_rounds: 1,
        dagger_episodes: 2,
        dagger_epochs: 0.2,
        ..common::short_run()
    }
}

/// Open-loop figures of the same weights (compared bit for bit below): equal
/// up to the last bits of an f64 mean. Measured: after a resume, one
/// near-zero predicted magnitude can differ in its last f32 bit, which moves
/// `magnitude_error_m` by about 5e-16 m.
fn assert_open_loop_close(a: &serde_json::Value, b: &serde_json::Value, line: usize) {
    assert_eq!(a["samples"], b["samples"], "line {line}");
    for k in [
        "direction_error_deg",
        "magnitude_error_m",
        "stop_precision",
        "stop_recall",
    ] {
        let (x, y) = (
            a[k].as_f64().expect("number"),
            b[k].as_f64().expect("number"),
        );
        assert!(
            (x - y).abs() <= 1e-9 * x.abs().max(1.0),
            "line {line}: {k} {x} vs {y}"
        );
    }
}

#[test]
fn a_run_stopped_after_a_stage2_checkpoint_resumes_to_the_same_log_and_model() {
    let devices = Devices::new(DeviceChoice::Flex).expect("flex");
    let full = temp("full");
    train_and_evaluate(&config(), &devices, &full, false, &Silent).expect("run");
    let want = log(&full);
    let phases: Vec<&str> = want.iter().filter_map(|v| v["phase"].as_str()).collect();
    for p in ["pretrain", "stage1", "stage2", "dagger1"] {
        assert!(phases.contains(&p), "{phases:?}");
    }
    // Open-loop figures on the held-out demonstrations after every phase.
    let open: Vec<&serde_json::Value> = want.iter().filter_map(|v| v.get("open_loop")).collect();
    assert_eq!(open.len(), 3);
    // And of the last step's weights beside the weight average, kept from
    // stage 2 on.
    let ema: Vec<&serde_json::Value> = want
        .iter()
        .filter_map(|v| v.get("open_loop_last"))
        .collect();
    assert_eq!(ema.len(), 2);
    for o in open.into_iter().chain(ema) {
        let deg = o["direction_error_deg"].as_f64().expect("degrees");
        assert!((0.0..=180.0).contains(&deg), "{o}");
        assert!(o["samples"].as_u64().expect("count") > 0);
    }
    // A second fresh run into the same folder is refused.
    let again = train_and_evaluate(&config(), &devices, &full, false, &Silent);
    assert!(matches!(again, Err(TrainError::RunExists { .. })));

    let cut = temp("cut");
    let stop = StopInStage2::default();
    let e = train_and_evaluate(&config(), &devices, &cut, false, &stop).expect_err("stopped");
    match e {
        TrainError::Interrupted { phase, step, .. } => {
            assert_eq!((phase, step), (Phase::Stage2, 3));
        }
        other => panic!("expected an interruption, got {other}"),
    }
    let partial = log(&cut);
    assert!(partial.len() < want.len(), "stopped early");
    train_and_evaluate(&config(), &devices, &cut, true, &Silent).expect("resume");
    let got = log(&cut);
    assert_eq!(got.len(), want.len());
    for (i, (g, w)) in got.iter().zip(&want).enumerate() {
        let figures = |v: &serde_json::Value| {
            v.get("open_loop")
                .or_else(|| v.get("open_loop_last"))
                .cloned()
        };
        match (figures(g), figures(w)) {
            (Some(a), Some(b)) => assert_open_loop_close(&a, &b, i),
            _ => assert_eq!(
                g, w,
                "line {i}: the resumed run repeats the uninterrupted log"
            ),
        }
    }
    for f in [
        "model/model.safetensors",
        "model-no-dagger/model.safetensors",
        "model-last/model.safetensors",
    ] {
        assert_eq!(tensors(&cut.join(f)), tensors(&full.join(f)), "{f}");
    }
    assert_ne!(
        tensors(&full.join("model-last/model.safetensors")),
        tensors(&full.join("model/model.safetensors")),
        "the average is not the last step's weights"
    );
    for d in [full, cut] {
        std::fs::remove_dir_all(d).expect("clean");
    }
}
