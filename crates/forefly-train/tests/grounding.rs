//! `--grounding-weight 1` end to end on the tiny preset, in its own
//! process: the flex device's generator is shared, so a run beside the
//! pipeline test's would change that test's draws.

mod common;

use common::log;
use forefly_model::DeviceChoice;
use forefly_testkit::files::Scratch;
use forefly_train::{Devices, RunConfig, Silent, train_and_evaluate};

/// `--grounding-weight 1` end to end: the encoder's presence head is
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
