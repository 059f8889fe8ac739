//! What the command tests share: running `xtask` as a user would, under
//! a 4 GB address-space limit and a deadline, and scratch files.

// Each test binary uses part of this.
#![allow(dead_code)]

use forefly_testkit::files::Scratch;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// What a run under the limit gave.
pub(crate) struct Run {
    pub(crate) code: Option<i32>,
    pub(crate) stderr: String,
    pub(crate) stdout: String,
}

/// `xtask args` under `ulimit -v 4000000`, killed after 120 s; stdout to
/// a file so a large result costs the test nothing.
pub(crate) fn limited(args: &[&str]) -> Run {
    let dir = scratch("runs");
    let n = RUNS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let (out_path, err_path) = (dir.join(format!("{n}.out")), dir.join(format!("{n}.err")));
    let mut child = Command::new("sh")
        .arg("-c")
        .arg("ulimit -v 4000000 && exec \"$@\"")
        .arg("sh")
        .arg(env!("CARGO_BIN_EXE_xtask"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&out_path).expect("stdout file"))
        .stderr(std::fs::File::create(&err_path).expect("stderr file"))
        .spawn()
        .expect("sh runs");
    let deadline = Instant::now() + Duration::from_secs(120);
    let status = loop {
        if let Some(s) = child.try_wait().expect("wait") {
            break s;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            panic!("{args:?} hung (killed after 120 s)");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let read = |p: &Path| {
        let bytes = std::fs::read(p).expect("read output");
        // Only the head of a large stdout is of interest.
        String::from_utf8_lossy(&bytes[..bytes.len().min(1 << 16)]).into_owned()
    };
    Run {
        code: status.code(),
        stderr: read(&err_path),
        stdout: read(&out_path),
    }
}

static RUNS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// A scratch folder removed when the returned guard is dropped.
pub(crate) fn scratch(name: &str) -> Scratch {
    Scratch::dir(&format!("xtask-{name}"))
}

/// Asserts a typed error: exit 1, nothing on stdout, every needle in stderr.
pub(crate) fn refused(args: &[&str], needles: &[&str]) {
    let r = limited(args);
    assert_eq!(
        r.code,
        Some(1),
        "{args:?}: expected exit 1, stderr: {}",
        r.stderr
    );
    assert!(!r.stderr.contains("panicked"), "{args:?}: {}", r.stderr);
    for n in needles {
        assert!(r.stderr.contains(n), "{args:?}: {:?} lacks {n:?}", r.stderr);
    }
}

pub(crate) fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

pub(crate) fn fifo(path: &Path) {
    let ok = Command::new("mkfifo")
        .arg(path)
        .status()
        .expect("mkfifo runs");
    assert!(ok.success());
}

/// One logged training step: `(phase, step, loss)`.
pub(crate) type Loss = (String, u64, f64);

/// The losses of every training step a finished run in `out` logged
/// (train.jsonl; pretraining left out). A missing log or a line that is
/// not JSON fails the test.
pub(crate) fn losses(out: &Path) -> Vec<Loss> {
    let text = std::fs::read_to_string(out.join("train.jsonl")).expect("train.jsonl");
    logged(&text, true)
}

/// The same for a run that may still be writing: no log yet is no steps, a
/// line being written is left out.
pub(crate) fn losses_so_far(out: &Path) -> Vec<Loss> {
    let text = std::fs::read_to_string(out.join("train.jsonl")).unwrap_or_default();
    logged(&text, false)
}

fn logged(text: &str, whole: bool) -> Vec<Loss> {
    text.lines()
        .filter_map(|l| match serde_json::from_str::<serde_json::Value>(l) {
            Ok(v) => Some(v),
            Err(e) if whole => panic!("train.jsonl line {l:?}: {e}"),
            Err(_) => None,
        })
        .filter(|v| v["phase"] != "pretrain" && v.get("loss").is_some())
        .map(|v| {
            (
                v["phase"].as_str().expect("phase").to_string(),
                v["step"].as_u64().expect("step"),
                v["loss"].as_f64().expect("loss"),
            )
        })
        .collect()
}
