//! `cargo xtask train --data` and `cargo xtask eval --data` on the shipped
//! TravelUAV fixture, as the README gives them.

use forefly_testkit::files::Scratch;
use std::path::{Path, PathBuf};
use std::process::Command;

fn temp(name: &str) -> Scratch {
    Scratch::fresh(&format!("xdata-{name}"))
}

fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../datasets/traveluav-fixture")
}

fn xtask() -> Command {
    Command::new(env!("CARGO_BIN_EXE_xtask"))
}

#[test]
fn train_and_eval_on_the_traveluav_fixture() {
    let run = temp("run");
    let o = xtask()
        .args(["train", "--epochs", "1", "--pretrain-steps", "20", "--data"])
        .arg(fixture())
        .arg("--out")
        .arg(&run)
        .output()
        .expect("train");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    // Depth left to the data (TravelUAV's reader records none), the
    // episode count too; the closed loop is skipped, saying why.
    assert!(err.contains("no depth recorded"), "{err}");
    assert!(err.contains("1 trained on, 0 held out"), "{err}");
    assert!(err.contains("closed-loop evaluation skipped"), "{err}");
    assert!(run.join("model/model.safetensors").is_file());
    assert!(run.join("data.json").is_file());

    let json = run.join("open-loop.json");
    let o = xtask()
        .args(["eval", "--checkpoint"])
        .arg(run.join("model"))
        .arg("--data")
        .arg(fixture())
        .arg("--json")
        .arg(&json)
        .output()
        .expect("eval");
    let (out, err) = (
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr),
    );
    assert!(o.status.success(), "{err}");
    assert!(
        out.contains("| Split | samples | direction err (deg)"),
        "{out}"
    );
    assert!(out.contains("| unseen_map | 3 |"), "{out}");
    assert!(out.contains("| all | 3 |"), "{out}");
    assert!(err.contains("training-set figures"), "{err}");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("json")).expect("parse");
    assert_eq!(v["trained_on"], true);
    assert_eq!(v["splits"]["all"]["samples"], 3);

    // Without --checkpoint, and on a folder of neither layout: errors that say so.
    let o = xtask()
        .args(["eval", "--data"])
        .arg(fixture())
        .output()
        .expect("eval");
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--checkpoint"));
    let o = xtask()
        .args(["train", "--data"])
        .arg(run.join("model"))
        .arg("--out")
        .arg(temp("nothing"))
        .output()
        .expect("train");
    assert!(!o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("neither a gen-data dataset"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let _ = std::fs::remove_dir_all(run);
}
