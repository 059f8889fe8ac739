//! `--grounding-weight 1` end to end on the tiny preset, in its own
//! process: the flex device's generator is shared, so a run beside the
//! pipeline test's would change that test's draws.

mod common;

use common::log;
use forefly_model::DeviceChoice;
use forefly_testkit::files::Scratch;
use forefly_train::{Devices, RunConfig, Silent, train_and_evaluate};

/// `--grounding-weight 1 --detector false` end to end: the encoder's presence head is
/// pretrained and scored on held-out down views, every phase trains the
/// grounding head's two terms on labels read from the targets, and the
/// open-loop figures report its detection and reading.
#[test]
fn a_run_with_the_grounding_head_trains_and_reports_it() {
    let devices = Devices::new(DeviceChoice::Flex).expect("flex");
    let dir = Scratch::fresh("grounding-run");
    // With a convolutional stem too (history 29): its pretraining logs
    // the per-pixel probes' term, and every later phase reads features
    // through it.
    let config = RunConfig {
        grounding_weight: 1.0,
        detector: false,
        stem_channels: 4,
        ..common::short_run()
    };
    train_and_evaluate(&config, &devices, &dir, false, &Silent).expect("run");
    let lines = log(&dir);
    let presence = lines
        .iter()
        .find_map(|v| v.get("held_out_presence"))
        .expect("the presence head scored on held-out views");
    assert!(presence["views"].as_u64().expect("count") > 0, "{presence}");
    let pixels: Vec<f64> = lines
        .iter()
        .filter(|v| v["phase"] == "pretrain")
        .filter_map(|v| v.get("pixels").and_then(serde_json::Value::as_f64))
        .collect();
    assert_eq!(
        pixels.len(),
        config.pretrain_steps,
        "one per pretraining step"
    );
    assert!(
        pixels.iter().all(|p| p.is_finite() && *p > 0.0),
        "{pixels:?}"
    );
    for k in ["precision", "recall", "precision_half", "recall_half"] {
        let x = presence[k].as_f64().expect("share");
        assert!((0.0..=1.0).contains(&x), "{k} {x}");
    }
    // Both terms are in every training step's log, finite.
    let steps: Vec<&serde_json::Value> =
        lines.iter().filter(|v| v.get("phrase").is_some()).collect();
    assert!(!steps.is_empty());
    for s in &steps {
        for k in ["phrase", "target_below"] {
            assert!(s[k].as_f64().expect("nats").is_finite(), "{s}");
        }
    }
    // Every held-out demonstration of the built-in world has its target's
    // class and colour, so the phrase accuracy is a share of all of them.
    let open = lines
        .iter()
        .rev()
        .find_map(|v| v.get("open_loop"))
        .expect("open-loop figures");
    for k in ["target_precision", "target_recall", "phrase_accuracy"] {
        let x = open[k].as_f64().expect("share");
        assert!((0.0..=1.0).contains(&x), "{k} {x}: {open}");
    }
}

/// The default (the grounding head on the pixel detector) end to end: the
/// detector trains `RunConfig::detector_training_steps` steps (5/2 of the
/// pretraining steps) on its three terms, is
/// scored on held-out down views, and its pair scores of every frame's down
/// view are cached beside the features, `[T, 17, 48]`.
#[test]
fn the_default_trains_the_pixel_detector_and_caches_its_pair_scores() {
    let devices = Devices::new(DeviceChoice::Flex).expect("flex");
    let dir = Scratch::fresh("detector-run");
    let config = common::short_run();
    assert!(config.detector && config.grounding_weight > 0.0);
    train_and_evaluate(&config, &devices, &dir, false, &Silent).expect("run");
    let lines = log(&dir);
    let steps: Vec<&serde_json::Value> = lines
        .iter()
        .filter(|v| v.get("detector_step").is_some())
        .collect();
    assert_eq!(
        steps.len(),
        config.detector_training_steps(),
        "one line per detector step"
    );
    assert_eq!(steps.len(), config.pretrain_steps * 5 / 2);
    for s in &steps {
        for k in ["class", "colour", "cells"] {
            let x = s[k].as_f64().expect("nats");
            assert!(x.is_finite() && x >= 0.0, "{k}: {s}");
        }
    }
    let scores = lines
        .iter()
        .find_map(|v| v.get("held_out_detector"))
        .expect("the detector scored on held-out views");
    assert!(scores["views"].as_u64().expect("count") > 0, "{scores}");
    for k in ["precision", "recall", "precision_half", "recall_half"] {
        let x = scores[k].as_f64().expect("share");
        assert!((0.0..=1.0).contains(&x), "{k} {x}");
    }
    // No presence head on the tokens beside the detector.
    assert!(lines.iter().all(|v| v.get("held_out_presence").is_none()));
    let features: Vec<std::path::PathBuf> = std::fs::read_dir(dir.join("features"))
        .expect("features")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "safetensors"))
        .collect();
    assert!(!features.is_empty());
    for path in features {
        let bytes = std::fs::read(&path).expect("read");
        let st = safetensors::SafeTensors::deserialize(&bytes).expect("safetensors");
        let pairs = st.tensor("down_pairs").expect("pair scores cached");
        let views = st.tensor(forefly_agent::FEATURES_KEY).expect("features");
        assert_eq!(
            pairs.shape(),
            [views.shape()[0], 17, 48],
            "{}",
            path.display()
        );
    }
}
