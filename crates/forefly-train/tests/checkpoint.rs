//! Training checkpoints on disk: a run stopped after step k and resumed
//! from the checkpoint (a fresh process would do exactly this: a new model
//! from config.json, weights and ids from train.bpk, AdamW state from
//! optimizer.bpk) repeats the uninterrupted run's losses bit for bit; broken
//! checkpoints are typed errors.

mod common;

use common::{FlightEpisode, SHAPE, flight, smooth_features};
use forefly_losses::Objective;
use forefly_model::{DeviceChoice, ForeFly, ForeFlyConfig, HeadVariant};
use forefly_testkit::files::Scratch;
use forefly_train::{
    Phase, Progress, Schedule, Stage, StageConfig, StepLog, TrainError, TrainSet,
    latest_checkpoint, load_train_checkpoint, run_stage, save_train_checkpoint,
};

const STEPS: usize = 12;

fn stage() -> StageConfig {
    StageConfig {
        schedule: Schedule {
            peak: 3e-3,
            warmup: 2,
            total: STEPS,
            min_ratio: 0.1,
        },
        batch: 6,
        grad_clip: 1.0,
        weight_decay: 0.01,
        seed: 5,
        replicas: 1,
    }
}

fn temp(name: &str) -> Scratch {
    Scratch::dir(&format!("ckpt-{name}"))
}

#[test]
fn a_run_resumed_from_disk_repeats_the_uninterrupted_losses() {
    let device = DeviceChoice::Flex.device().expect("flex").autodiff();
    let config = ForeFlyConfig::tiny().with_head(HeadVariant::Fgar);
    let model: ForeFly = config.init(&device).expect("valid");
    let episode = FlightEpisode::new();
    let features = smooth_features(flight().len(), 32);
    let set = TrainSet::new(vec![episode.view(&features)], vec![episode.samples.clone()]);
    let sc = stage();
    let objective = Objective::paper();
    let root = temp("resume");

    // Uninterrupted, checkpointing every 5 steps.
    let mut all = Vec::new();
    let mut optim = sc.optimizer();
    run_stage(
        model,
        &Stage {
            set: &set,
            objective: &objective,
            config: sc,
            shape: SHAPE,
        },
        &mut optim,
        0..STEPS,
        std::slice::from_ref(&device),
        |m, o, l: &StepLog| {
            all.push(l.loss);
            if (l.step + 1).is_multiple_of(5) {
                let p = Progress {
                    phase: Phase::Stage2,
                    step: l.step + 1,
                    done: false,
                };
                save_train_checkpoint(&root, &config, m, o, None, &p)?;
            }
            Ok(())
        },
    )
    .expect("train");
    // Two checkpoints are kept (steps 5 and 10); `latest` names step 10.
    let latest = latest_checkpoint(&root).expect("ok").expect("some");
    assert!(latest.ends_with("stage2-000010"), "{}", latest.display());
    assert!(root.join("stage2-000005").is_dir());

    // Resume from step 5 in a fresh model and optimizer.
    let r =
        load_train_checkpoint(&root.join("stage2-000005"), sc.optimizer(), &device).expect("load");
    assert_eq!(r.progress.step, 5);
    assert_eq!(r.config.head, HeadVariant::Fgar);
    let mut resumed = all[..5].to_vec();
    let mut optim = r.optim;
    run_stage(
        r.model,
        &Stage {
            set: &set,
            objective: &objective,
            config: sc,
            shape: SHAPE,
        },
        &mut optim,
        5..STEPS,
        std::slice::from_ref(&device),
        |_, _, l: &StepLog| {
            resumed.push(l.loss);
            Ok(())
        },
    )
    .expect("train");
    assert_eq!(
        resumed, all,
        "bit-identical losses after a resume from disk"
    );

    // The user-facing copy is a normal checkpoint.
    let (c, _) =
        forefly_model::load_checkpoint(&latest, &DeviceChoice::Flex.device().expect("flex"))
            .expect("model checkpoint");
    assert_eq!(c.head, HeadVariant::Fgar);

    // Broken checkpoints.
    let dir = root.join("stage2-000005");
    std::fs::write(dir.join("optimizer.bpk"), b"not a burnpack").expect("write");
    match load_train_checkpoint(&dir, sc.optimizer(), &device) {
        Err(TrainError::Checkpoint { path, .. }) => assert!(path.ends_with("optimizer.bpk")),
        Err(e) => panic!("expected a checkpoint error, got {e}"),
        Ok(_) => panic!("expected a checkpoint error, got a model"),
    }
    std::fs::write(dir.join("progress.json"), b"{\"phase\": 3}").expect("write");
    assert!(matches!(
        load_train_checkpoint(&dir, sc.optimizer(), &device),
        Err(TrainError::Checkpoint { .. })
    ));
    std::fs::remove_file(latest.join("train.bpk")).expect("rm");
    assert!(matches!(
        load_train_checkpoint(&latest, sc.optimizer(), &device),
        Err(TrainError::Checkpoint { .. })
    ));
    std::fs::write(root.join("latest"), b"../elsewhere").expect("write");
    assert!(matches!(
        latest_checkpoint(&root),
        Err(TrainError::Checkpoint { .. })
    ));
    let _ = std::fs::remove_dir_all(&root);
}
