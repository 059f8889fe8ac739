//! `cargo xtask train` end to end on the tiny preset (CI's smoke test): a
//! few demonstrations, a few steps of both stages and a DAgger round,
//! checkpoints, evaluation; then the same run killed with SIGKILL in stage 2,
//! stopped by SIGTERM in stage 1, and killed at seeded random moments, each
//! resumed, gives the same losses as the uninterrupted run; a second writer
//! on a held folder is refused; then `eval --checkpoint` (and signals to
//! it) and `plot` on what it left.

mod common;

use common::losses;
use forefly_testkit::files::Scratch;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn temp(name: &str) -> Scratch {
    Scratch::fresh(&format!("train-{name}"))
}

const ARGS: &[&str] = &[
    "train",
    "--preset",
    "tiny",
    "--episodes",
    "4",
    "--holdout-episodes",
    "2",
    "--eval-episodes",
    "1",
    "--pretrain-steps",
    "4",
    "--epochs",
    "1.5",
    "--batch",
    "8",
    "--dagger-rounds",
    "1",
    "--dagger-episodes",
    "2",
    "--dagger-epochs",
    "0.2",
    "--checkpoint-every",
    "3",
];

fn train(out: &Path, extra: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_xtask"));
    c.args(ARGS).arg("--out").arg(out).args(extra);
    c
}

/// `train --no-eval` into `out` as a child process, its output dropped.
fn spawn_quiet(out: &Path) -> std::process::Child {
    train(out, &["--no-eval"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn")
}

/// Sends `SIG<name>` to `child` with kill(1).
fn signal(child: &std::process::Child, name: &str) {
    let ok = Command::new("kill")
        .arg(format!("-{name}"))
        .arg(child.id().to_string())
        .status()
        .expect("kill");
    assert!(ok.success(), "kill -{name}");
}

/// Waits until `out`'s latest checkpoint is of `phase`.
fn wait_for_checkpoint(out: &Path, phase: &str, child: &mut std::process::Child) {
    let started = Instant::now();
    let latest = out.join("checkpoints").join("latest");
    loop {
        let name = std::fs::read_to_string(&latest).unwrap_or_default();
        if name.starts_with(phase) {
            return;
        }
        assert!(
            child.try_wait().expect("wait").is_none(),
            "the run ended before {phase} was checkpointed"
        );
        assert!(started.elapsed() < Duration::from_secs(600), "timeout");
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[test]
fn train_kill_resume_eval_and_plot() {
    // Uninterrupted.
    let full = temp("full");
    let o = train(&full, &[]).output().expect("run");
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    let table = String::from_utf8_lossy(&o.stdout);
    for row in [
        "| forefly | seen |",
        "| forefly-no-dagger |",
        "| random |",
        "| fixed |",
        "| bearing |",
    ] {
        assert!(table.contains(row), "{table}");
    }
    let results: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(full.join("results.json")).expect("results"))
            .expect("json");
    for key in ["forefly", "forefly_no_dagger", "random", "fixed", "bearing"] {
        assert_eq!(results[key]["all"]["full"]["n"], 3, "{key}");
        assert_eq!(results["outcomes"][key]["all"]["full"]["n"], 3, "{key}");
    }
    // The two held-out training episodes, closed loop (what to tune on).
    for key in ["forefly", "forefly_no_dagger", "bearing"] {
        assert_eq!(results["holdout"][key]["seen"]["full"]["n"], 2, "{key}");
    }
    for f in [
        "loss.png",
        "model/model.safetensors",
        "model/config.json",
        "episodes/forefly-seen.jsonl",
    ] {
        assert!(full.join(f).is_file(), "{f}");
    }
    let want = losses(&full);
    let phases: Vec<&str> = want.iter().map(|(p, _, _)| p.as_str()).collect();
    for p in ["stage1", "stage2", "dagger1"] {
        assert!(phases.contains(&p), "{phases:?}");
    }
    // A second run into the same folder without --resume is refused.
    let again = train(&full, &[]).output().expect("run");
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("--resume"));

    // Killed once stage 2 has a checkpoint, then resumed.
    let cut = temp("cut");
    let clock = Instant::now();
    let mut child = spawn_quiet(&cut);
    wait_for_checkpoint(&cut, "stage2", &mut child);
    child.kill().expect("SIGKILL");
    let _ = child.wait();
    let o = train(&cut, &["--resume"]).output().expect("resume");
    // About one uninterrupted `--no-eval` run: the random kills below fall
    // inside it.
    let run_ms = clock.elapsed().as_millis() as u64;
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains("resuming from"));
    assert_eq!(
        losses(&cut),
        want,
        "the resumed run repeats the uninterrupted losses"
    );

    // A second writer while a live process holds the folder (this one):
    // refused at once, naming the folder and the holder.
    let held = forefly_train::RunLock::acquire(&cut).expect("lock");
    let o = train(&cut, &["--resume"]).output().expect("second writer");
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{stderr}");
    assert!(
        stderr.contains(&format!("in use by process {}", std::process::id())),
        "{stderr}"
    );
    drop(held);

    // SIGTERM in stage 1: a checkpoint of the current step, exit 143 within
    // 10 s saying where to resume; --resume repeats the uninterrupted run.
    let term = temp("sigterm");
    let mut child = train(&term, &["--no-eval"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn");
    wait_for_checkpoint(&term, "stage1", &mut child);
    signal(&child, "TERM");
    let sent = Instant::now();
    let o = child.wait_with_output().expect("wait");
    assert!(
        sent.elapsed() < Duration::from_secs(10),
        "{:?}",
        sent.elapsed()
    );
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(143), "{stderr}");
    assert!(stderr.contains("SIGTERM"), "{stderr}");
    assert!(stderr.contains("with a checkpoint"), "{stderr}");
    let o = train(&term, &["--resume"]).output().expect("resume");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(losses(&term), want, "resumed after SIGTERM");

    // kill -9 at seeded random moments of the run (FOREFLY_KILL_TRIES,
    // default 1; the 20 tries: FOREFLY_KILL_TRIES=20), each resumed.
    let tries: u64 = std::env::var("FOREFLY_KILL_TRIES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1);
    let mut rng = 0x9e37_79b9_7f4a_7c15u64;
    let mut run_ms = run_ms;
    for k in 0..tries {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        let at = Duration::from_millis(300 + rng % (run_ms.max(400) - 300));
        let dir = temp(&format!("kill{k}"));
        let mut child = spawn_quiet(&dir);
        // Sleep until `at`, or until the run ends first (then later draws
        // fall within its length).
        let started = Instant::now();
        let ended = loop {
            if child.try_wait().expect("wait").is_some() {
                run_ms = run_ms.min(started.elapsed().as_millis() as u64).max(400);
                break true;
            }
            if started.elapsed() >= at {
                break false;
            }
            std::thread::sleep(Duration::from_millis(5));
        };
        let _ = child.kill();
        let _ = child.wait();
        let o = train(&dir, &["--resume"]).output().expect("resume");
        assert!(
            o.status.success(),
            "try {k} (killed at {at:?}): {}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert_eq!(losses(&dir), want, "try {k}: killed at {at:?}");
        eprintln!("kill -9 try {k}: at {at:?} (ended before: {ended}), resumed to the same losses");
    }

    // eval --checkpoint and plot on what the run left.
    let eps = full.join("eval.jsonl");
    let o = Command::new(env!("CARGO_BIN_EXE_xtask"))
        .args(["eval", "--split", "all", "--episodes", "1", "--checkpoint"])
        .arg(full.join("model"))
        .arg("--out")
        .arg(&eps)
        .output()
        .expect("eval");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("| seen |"));
    let evaluated = std::fs::read_to_string(&eps).expect("episodes");
    let from_train: String = ["seen", "unseen_map", "unseen_object"]
        .iter()
        .map(|s| {
            std::fs::read_to_string(full.join(format!("episodes/forefly-{s}.jsonl"))).expect("ep")
        })
        .collect();
    assert_eq!(
        evaluated, from_train,
        "eval --checkpoint flies as train's evaluation did"
    );
    // Signals to `eval`, which has nothing to save: two SIGINTs exit at once
    // (130), one SIGTERM within seconds (143); no half-written --out file.
    for (signals, code) in [(&["INT", "INT"][..], 130), (&["TERM"][..], 143)] {
        let part = full.join("signalled.jsonl");
        let child = Command::new(env!("CARGO_BIN_EXE_xtask"))
            .args([
                "eval",
                "--split",
                "all",
                "--episodes",
                "300",
                "--checkpoint",
            ])
            .arg(full.join("model"))
            .arg("--out")
            .arg(&part)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("eval");
        std::thread::sleep(Duration::from_millis(1500));
        let sent = Instant::now();
        for s in signals {
            signal(&child, s);
            std::thread::sleep(Duration::from_millis(200));
        }
        let o = child.wait_with_output().expect("wait");
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(code), "{stderr}");
        assert!(
            sent.elapsed() < Duration::from_secs(10),
            "{:?}",
            sent.elapsed()
        );
        let why = if signals.len() == 2 {
            "a second signal"
        } else {
            "nothing to save"
        };
        assert!(stderr.contains(why), "{stderr}");
        assert!(!part.exists(), "no half-written episodes file");
    }

    let plots = full.join("plots");
    let o = Command::new(env!("CARGO_BIN_EXE_xtask"))
        .args(["plot", "--size", "200", "--episodes"])
        .arg(&eps)
        .arg("--out")
        .arg(&plots)
        .output()
        .expect("plot");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read_dir(&plots).expect("plots").count(), 3);

    // A broken checkpoint is a clear error.
    std::fs::write(full.join("model/model.safetensors"), b"garbage").expect("write");
    let o = Command::new(env!("CARGO_BIN_EXE_xtask"))
        .args(["eval", "--episodes", "1", "--checkpoint"])
        .arg(full.join("model"))
        .output()
        .expect("eval");
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("model.safetensors"));
    let _ = std::fs::remove_dir_all(&full);
    let _ = std::fs::remove_dir_all(&cut);
}

/// `cargo xtask train` is `forefly_train::train_and_evaluate` with progress
/// bars: the example's configuration gives the same ForeFly report both ways.
/// The CLI names its two replicas' devices (`--devices flex,flex`, the
/// command of docs/scale.md), the library leaves them to the default (two
/// replicas on the one flex device): the same run.
#[test]
fn the_cli_and_the_library_give_the_same_results() {
    let cli = temp("cli");
    let o = Command::new(env!("CARGO_BIN_EXE_xtask"))
        .args([
            "train",
            "--devices",
            "flex,flex",
            "--episodes",
            "8",
            "--epochs",
            "1",
            "--dagger-rounds",
            "0",
            "--eval-episodes",
            "4",
            "--pretrain-steps",
            "20",
            "--holdout-episodes",
            "4",
            "--out",
        ])
        .arg(&cli)
        .output()
        .expect("run");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let lib = temp("lib");
    let config = forefly_train::RunConfig {
        episodes: 8,
        epochs: 1.0,
        dagger_rounds: 0,
        eval_episodes: 4,
        pretrain_steps: 20,
        holdout_episodes: 4,
        ..forefly_train::RunConfig::default()
    };
    let devices = forefly_train::Devices::new(forefly_model::DeviceChoice::Flex).expect("flex");
    forefly_train::train_and_evaluate(&config, &devices, &lib, false, &forefly_train::Silent)
        .expect("library run");
    let read = |d: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(d.join("results.json")).expect("results"))
            .expect("json")
    };
    let (a, b) = (read(&cli), read(&lib));
    for key in [
        "forefly", "random", "fixed", "bearing", "outcomes", "holdout",
    ] {
        assert_eq!(a[key], b[key], "{key}");
    }
    assert_eq!(a["forefly"]["all"]["full"]["n"], 12);
    assert_eq!(a["run"]["device"], "flex,flex");
    assert_eq!(b["run"]["device"], "flex");
    for d in [cli, lib] {
        let _ = std::fs::remove_dir_all(d);
    }
}
