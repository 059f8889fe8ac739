//! The whole pipeline in process on the tiny preset: a run stopped by its
//! observer after a stage-2 checkpoint and resumed writes the same log as
//! the uninterrupted run, and lands the same model.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

use forefly_model::DeviceChoice;
use forefly_train::{
    Devices, Flow, Observer, Phase, Progress, RunConfig, Silent, TrainError, train_and_evaluate,
};

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("forefly-pipeline-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn config() -> RunConfig {
    RunConfig {
        episodes: 4,
        eval_episodes: 1,
        pretrain_steps: 4,
        epochs: 1.5,
        batch: 8,
        dagger_rounds: 1,
        dagger_episodes: 2,
        dagger_epochs: 0.2,
        checkpoint_every: 3,
        evaluate: false,
        ..RunConfig::default()
    }
}

/// Stops the run at the first stage-2 checkpoint.
#[derive(Default)]
struct StopInStage2 {
    stopped: AtomicBool,
}

impl Observer for StopInStage2 {
    fn checkpointed(&self, progress: &Progress) -> Flow {
        if progress.phase == Phase::Stage2 && !self.stopped.swap(true, Ordering::SeqCst) {
            Flow::Stop
        } else {
            Flow::Continue
        }
    }
}

/// Every line of the log but its timing.
fn log(out: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(out.join("train.jsonl"))
        .expect("log")
        .lines()
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).expect("json line");
            if let Some(o) = v.as_object_mut() {
                o.remove("steps_per_s");
            }
            v
        })
        .collect()
}

/// Every tensor of a safetensors file by name, as bytes (burn's metadata
/// map is written in no fixed order, so the files themselves may differ).
fn tensors(path: &Path) -> Vec<(String, Vec<u8>)> {
    let bytes = std::fs::read(path).expect("weights");
    let st = safetensors::SafeTensors::deserialize(&bytes).expect("safetensors");
    let mut out: Vec<(String, Vec<u8>)> = st
        .tensors()
        .into_iter()
        .map(|(name, view)| (name, view.data().to_vec()))
        .collect();
    out.sort();
    assert!(!out.is_empty());
    out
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
    assert_eq!(
        log(&cut),
        want,
        "the resumed run repeats the uninterrupted log"
    );
    for f in [
        "model/model.safetensors",
        "model-no-dagger/model.safetensors",
    ] {
        assert_eq!(tensors(&cut.join(f)), tensors(&full.join(f)), "{f}");
    }
    for d in [full, cut] {
        std::fs::remove_dir_all(d).expect("clean");
    }
}
