//! The front door: every name `forefly_train` exported before the policy
//! moved into `forefly-agent` (and before the crate was split into `data/`,
//! `fit/` and `run/`) still resolves from the crate root, with the values a
//! run folder's layout depends on.

#![allow(unused_imports)]

use std::any::type_name;

// Every public name of the crate root, as of the tree before the split.
use forefly_train::{
    Baseline, BatchShape, BearingPolicy, CHECKPOINTS_DIR, DATA_FILE, DETOUR_DEG, DETOUR_FROM_M,
    DataPlan, DataRecord, Demo, DemonstrationSet, Devices, ENCODER_FILE, EpisodeFeatures,
    EpisodeView, EvalSet, FEATURES_DIR, FEATURES_KEY, FlightConfig, FlightTimes, Flow,
    GUIDANCE_DIMS, GUIDANCE_SCALE_M, GUIDANCE_Z_SCALE_M, GuidanceConfig, LAST_DIR, LATEST_FILE,
    LOG_FILE, MODEL_DIR, NO_DAGGER_DIR, Observer, OpenLoop, PRETRAIN_MAX_EPISODES, ParallelGrads,
    Phase, PolicyReport, Prepared, PretrainConfig, PretrainLog, Progress, RESULTS_FILE, Result,
    Resumed, Rollout, Run, RunConfig, RunLog, RunOutcome, Schedule, Silent, Stage, StageConfig,
    StepLog, TURN_DEG, TrainBatch, TrainError, TrainSet, UnknownPhase, WeightAverage,
    corrected_demo, demonstration, evaluate_baseline, evaluate_model, evaluate_recorded, fly,
    fly_timed, guidance, latest_checkpoint, load_train_checkpoint, make_batch, open_loop,
    parallel_grads, pretrain_encoder, read_progress, render_demonstrations, replica, replica_on,
    report, run_stage, save_train_checkpoint, start_bearing, thread_pools, train_and_evaluate,
    write_dataset, write_policy_episodes,
};

#[test]
fn the_run_folder_layout_is_unchanged() {
    assert_eq!(
        [
            MODEL_DIR,
            NO_DAGGER_DIR,
            LAST_DIR,
            CHECKPOINTS_DIR,
            LATEST_FILE,
            ENCODER_FILE,
            FEATURES_DIR,
            FEATURES_KEY,
            DATA_FILE,
            LOG_FILE,
            RESULTS_FILE,
        ],
        [
            "model",
            "model-no-dagger",
            "model-last",
            "checkpoints",
            "latest",
            "encoder.safetensors",
            "features",
            "features",
            "data.json",
            "train.jsonl",
            "results.json",
        ]
    );
    assert_eq!(GUIDANCE_DIMS, 6);
    assert_eq!((GUIDANCE_SCALE_M, GUIDANCE_Z_SCALE_M), (100.0, 10.0));
    assert_eq!((TURN_DEG, DETOUR_DEG, DETOUR_FROM_M), (15.0, 30.0, 20.0));
    assert_eq!(PRETRAIN_MAX_EPISODES, 256);
}

#[test]
fn the_policy_you_fly_is_forefly_agent_s_and_training_is_this_crate_s() {
    // Re-exported from forefly-agent: the same types, not copies.
    for name in [
        type_name::<Baseline>(),
        type_name::<BatchShape>(),
        type_name::<BearingPolicy>(),
        type_name::<EpisodeFeatures>(),
        type_name::<EpisodeView<'static>>(),
        type_name::<EvalSet>(),
        type_name::<FlightConfig>(),
        type_name::<FlightTimes>(),
        type_name::<GuidanceConfig>(),
        type_name::<PolicyReport>(),
        type_name::<Rollout>(),
        type_name::<TrainBatch>(),
    ] {
        assert!(name.starts_with("forefly_agent::"), "{name}");
    }
    assert_eq!(
        type_name::<Rollout>(),
        type_name::<forefly_agent::Rollout>()
    );
    for name in [
        type_name::<Demo>(),
        type_name::<DataPlan>(),
        type_name::<TrainSet<'static>>(),
        type_name::<Progress>(),
        type_name::<Run<'static>>(),
        type_name::<RunConfig>(),
        type_name::<TrainError>(),
        type_name::<Prepared>(),
    ] {
        assert!(name.starts_with("forefly_train::"), "{name}");
    }
}

#[test]
fn agent_errors_keep_their_train_error_variants() {
    // A caller matching on TrainError sees the variant it saw before the move.
    let e: TrainError = EpisodeFeatures::from_values(0, 4, Vec::new())
        .expect_err("no frame")
        .into();
    assert!(matches!(
        e,
        TrainError::FeatureShape {
            values: 0,
            steps: 0,
            d: 4,
            expected: 0
        }
    ));
    let e: TrainError = "nope".parse::<Baseline>().expect_err("unknown").into();
    assert!(matches!(e, TrainError::UnknownPolicy { ref name } if name == "nope"));
}
