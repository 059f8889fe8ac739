//! Training on recorded data (`RunConfig::data`): a gen-data folder trains
//! exactly as the in-memory demonstrations it was written from, the
//! TravelUAV fixture trains and scores open loop, and a broken dataset stops
//! with the reader's typed error before any training step.

mod common;

use forefly_testkit::files::Scratch;
use std::path::{Path, PathBuf};

use common::{log, tensors};
use forefly_data::{DataError, Dataset};
use forefly_model::{DeviceChoice, InstructionTokenizer};
use forefly_train::{
    DataRecord, DemonstrationSet, Devices, RunConfig, Silent, TrainError, evaluate_recorded,
    train_and_evaluate, write_dataset,
};

/// burn's seeded generator is the process's: runs in parallel tests would
/// draw from it in turns, so the runs here take turns.
static ONE_RUN_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    ONE_RUN_AT_A_TIME
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

fn temp(name: &str) -> Scratch {
    Scratch::fresh(&format!("data-run-{name}"))
}

fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../datasets/traveluav-fixture")
}

fn config() -> RunConfig {
    RunConfig {
        episodes: 4,
        holdout_episodes: 2,
        pretrain_steps: 4,
        epochs: 1.0,
        batch: 8,
        dagger_rounds: 0,
        evaluate: false,
        ..RunConfig::default()
    }
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).expect("dir");
    for e in std::fs::read_dir(from).expect("read") {
        let p = e.expect("entry").path();
        let q = to.join(p.file_name().expect("name"));
        if p.is_dir() {
            copy_dir(&p, &q);
        } else {
            std::fs::copy(&p, &q).expect("copy");
        }
    }
}

fn stage_lines(out: &Path) -> usize {
    if !out.join("train.jsonl").is_file() {
        return 0;
    }
    log(out)
        .iter()
        .filter(|v| v["phase"].as_str().is_some_and(|p| p.starts_with("stage")))
        .count()
}

#[test]
fn a_gen_data_folder_trains_bit_for_bit_as_the_in_memory_demonstrations() {
    let _turn = serial();
    let devices = Devices::new(DeviceChoice::Flex).expect("flex");
    let data = temp("gen");
    let c = config();
    let set = DemonstrationSet::training(c.episodes + c.holdout_episodes, 48, 2);
    write_dataset(&data, &set, &Silent).expect("gen-data");

    let memory = temp("memory");
    train_and_evaluate(&c, &devices, &memory, false, &Silent).expect("in memory");
    let disk = temp("disk");
    let from_disk = RunConfig {
        data: Some(data.to_path_buf()),
        ..config()
    };
    train_and_evaluate(&from_disk, &devices, &disk, false, &Silent).expect("from the folder");

    let (want, got) = (log(&memory), log(&disk));
    assert!(stage_lines(&memory) > 0);
    assert_eq!(
        got, want,
        "same pretraining, stage losses and open-loop figures"
    );
    assert_eq!(
        tensors(&disk.join("model/model.safetensors")),
        tensors(&memory.join("model/model.safetensors"))
    );
    let record = DataRecord::load(&disk).expect("read").expect("data.json");
    assert_eq!((record.train.len(), record.holdout.len()), (4, 2));
    assert_eq!(record.layout, "episodes");
    assert_eq!(record.encoder_pretrained_on, "dataset");
    assert!(
        record.in_world,
        "this world's episodes: DAgger can fly them"
    );
    assert!(DataRecord::load(&memory).expect("read").is_none());
    for d in [data, memory, disk] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn the_traveluav_fixture_trains_and_scores_open_loop() {
    let _turn = serial();
    let devices = Devices::new(DeviceChoice::Flex).expect("flex");
    let out = temp("traveluav");
    let c = RunConfig {
        data: Some(fixture()),
        depth: false,
        episodes: 1,
        // Asked for, but they fly the built-in world: skipped.
        dagger_rounds: 1,
        evaluate: true,
        ..config()
    };
    let outcome = train_and_evaluate(&c, &devices, &out, false, &Silent).expect("run");
    assert!(
        outcome.results.is_none(),
        "no closed loop for TravelUAV data"
    );
    assert!(out.join("model/model.safetensors").is_file());
    assert!(!out.join("dagger").exists());
    let phases: Vec<String> = log(&out)
        .iter()
        .filter_map(|v| v["phase"].as_str().map(str::to_owned))
        .collect();
    assert!(phases.iter().any(|p| p == "stage2"), "{phases:?}");
    assert!(
        !phases.iter().any(|p| p.starts_with("dagger")),
        "{phases:?}"
    );
    let record = DataRecord::load(&out).expect("read").expect("data.json");
    assert_eq!(record.train, vec!["ModularPark-traj_0001".to_owned()]);
    assert!(record.holdout.is_empty() && !record.in_world);
    assert_eq!(record.encoder_pretrained_on, "built-in world");

    let (_, model) =
        forefly_model::load_checkpoint(&out.join("model"), &devices.plain).expect("checkpoint");
    let dataset = Dataset::open(&fixture()).expect("dataset");
    let tokenizer = InstructionTokenizer::builtin().expect("tokenizer");
    let rows = evaluate_recorded(&model, &tokenizer, &dataset, &[0], &devices.plain, &Silent)
        .expect("open loop");
    let names: Vec<&str> = rows.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, ["unseen_map", "all"]);
    let all = rows[1].1;
    assert_eq!(all, rows[0].1);
    // Three states: two moves of 10 m and the stop.
    assert_eq!(all.samples, 3);
    assert!((0.0..=180.0).contains(&all.direction_error_deg));
    assert!(all.world_loss.is_finite() && all.action_loss.is_finite());
    let _ = std::fs::remove_dir_all(out);
}

#[test]
fn a_broken_dataset_stops_with_the_readers_error_before_training() {
    let _turn = serial();
    let devices = Devices::new(DeviceChoice::Flex).expect("flex");
    // A TravelUAV trajectory that lost an image.
    let broken = temp("broken-traveluav");
    copy_dir(&fixture(), &broken);
    std::fs::remove_file(broken.join("ModularPark/traj_0001/leftcamera/000001.png"))
        .expect("remove");
    let out = temp("broken-run");
    let c = RunConfig {
        data: Some(broken.to_path_buf()),
        depth: false,
        episodes: 1,
        ..config()
    };
    match train_and_evaluate(&c, &devices, &out, false, &Silent) {
        Err(TrainError::Data(DataError::FrameCount {
            path,
            expected,
            got,
        })) => {
            assert!(path.ends_with("leftcamera"), "{}", path.display());
            assert_eq!((expected, got), (3, 2));
        }
        other => panic!("expected the reader's frame count error, got {other:?}"),
    }
    assert_eq!(stage_lines(&out), 0);

    // The fixture with depth asked for: it records none.
    let out2 = temp("no-depth");
    let c = RunConfig {
        data: Some(fixture()),
        depth: true,
        episodes: 1,
        ..config()
    };
    let e = train_and_evaluate(&c, &devices, &out2, false, &Silent).expect_err("no depth");
    assert!(
        matches!(e, TrainError::DataWithoutDepth { ref episode, channels: 4 } if episode == "ModularPark-traj_0001"),
        "{e}"
    );
    assert!(e.to_string().contains("--depth false"), "{e}");
    assert_eq!(stage_lines(&out2), 0);

    // A gen-data episode with a non-finite pose, and a folder of neither layout.
    let generated = temp("broken-gen");
    write_dataset(&generated, &DemonstrationSet::training(2, 48, 1), &Silent).expect("gen-data");
    let ids = Dataset::open(&generated).expect("open").entries().to_vec();
    let meta = ids[1].dir.join("episode.json");
    let text = std::fs::read_to_string(&meta).expect("json");
    let bad = text.replacen("\"yaw_rad\": ", "\"yaw_rad\": \"x\", \"was\": ", 1);
    assert_ne!(bad, text);
    std::fs::write(&meta, bad).expect("write");
    let out3 = temp("broken-gen-run");
    let c = RunConfig {
        data: Some(generated.to_path_buf()),
        episodes: 1,
        holdout_episodes: 1,
        ..config()
    };
    let e = train_and_evaluate(&c, &devices, &out3, false, &Silent).expect_err("bad pose");
    assert!(e.to_string().contains("episode.json"), "{e}");
    assert_eq!(stage_lines(&out3), 0);
    let empty = temp("empty");
    std::fs::create_dir_all(&empty).expect("dir");
    let c = RunConfig {
        data: Some(empty.to_path_buf()),
        ..config()
    };
    let e = train_and_evaluate(&c, &devices, &temp("empty-run"), false, &Silent)
        .expect_err("no layout");
    assert!(
        matches!(e, TrainError::Data(DataError::Layout { .. })),
        "{e}"
    );
    for d in [broken, out, out2, generated, out3, empty] {
        let _ = std::fs::remove_dir_all(d);
    }
}
