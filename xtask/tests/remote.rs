//! Training across processes on burn's remote backend, on loopback: two
//! `cargo xtask serve` workers and a trainer with `--devices
//! ws://127.0.0.1:P1,ws://127.0.0.1:P2` give the losses of two local
//! replicas of the same batches; a worker killed mid-run stops the trainer
//! within 30 s with an error naming its address and the last checkpoint;
//! once it is back, `--resume` finishes the run with the same losses.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

mod common;

use common::{Loss, losses, losses_so_far};
use forefly_testkit::files::Scratch;

const ARGS: &[&str] = &[
    "train",
    "--preset",
    "tiny",
    "--episodes",
    "4",
    "--holdout-episodes",
    "2",
    "--pretrain-steps",
    "4",
    "--perturbed-episodes",
    "2",
    "--epochs",
    "1.5",
    "--batch",
    "8",
    "--dagger-rounds",
    "0",
    "--checkpoint-every",
    "3",
    "--no-eval",
];

/// A worker process, killed when dropped (also when an assertion fails).
struct Worker(Child);

impl Drop for Worker {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A `serve` worker on `port` (0: a free one); returns it with its port,
/// once it has bound (its first line says so).
fn worker(port: u16) -> (Worker, u16) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_xtask"))
        .args(["serve", "--listen", &format!("127.0.0.1:{port}")])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn serve");
    let stdout = child.stdout.take().expect("stdout");
    let mut lines = BufReader::new(stdout).lines();
    let first = lines.next().expect("a first line").expect("utf-8");
    // "serving flex on ws://127.0.0.1:PORT (...)"
    let port = first
        .split("ws://127.0.0.1:")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|p| p.parse().ok())
        .unwrap_or_else(|| panic!("no port in {first:?}"));
    // Keep reading (the session lines) so the worker never blocks on a
    // full pipe.
    std::thread::spawn(move || for _ in lines {});
    (Worker(child), port)
}

fn train(out: &Path, devices: &str, extra: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_xtask"));
    c.args(ARGS)
        .args(["--devices", devices])
        .arg("--out")
        .arg(out)
        .args(extra);
    c
}

fn assert_close(got: &[Loss], want: &[Loss], what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: steps");
    for (g, w) in got.iter().zip(want) {
        assert_eq!((&g.0, g.1), (&w.0, w.1), "{what}");
        assert!(
            (g.2 - w.2).abs() <= 1e-5 * w.2.abs().max(1.0),
            "{what}: {} step {}: {} against {}",
            w.0,
            w.1,
            g.2,
            w.2
        );
    }
}

#[test]
fn two_workers_train_like_two_local_replicas_and_a_lost_one_resumes() {
    let (a, pa) = worker(0);
    let (b, pb) = worker(0);
    let remote = format!("ws://127.0.0.1:{pa},ws://127.0.0.1:{pb}");

    let local = Scratch::fresh("remote-local");
    let o = train(&local, "flex,flex", &[]).output().expect("local run");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let want = losses(&local);
    assert!(want.len() >= 20, "{} steps", want.len());

    let far = Scratch::fresh("remote-far");
    let o = train(&far, &remote, &[]).output().expect("remote run");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_close(
        &losses(&far),
        &want,
        "two workers against two local replicas",
    );

    // Worker b killed after step 7 of the first stage.
    let cut = Scratch::fresh("remote-cut");
    let mut trainer = train(&cut, &remote, &[])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn trainer");
    let started = Instant::now();
    while losses_so_far(&cut).len() < 8 {
        assert!(
            trainer.try_wait().expect("wait").is_none(),
            "the run ended before step 7"
        );
        assert!(started.elapsed() < Duration::from_secs(600), "timeout");
        std::thread::sleep(Duration::from_millis(5));
    }
    drop(b);
    let killed = Instant::now();
    let status = loop {
        if let Some(s) = trainer.try_wait().expect("wait") {
            break s;
        }
        assert!(
            killed.elapsed() < Duration::from_secs(30),
            "the trainer did not stop within 30 s of its worker's end"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut stderr = String::new();
    std::io::Read::read_to_string(&mut trainer.stderr.take().expect("stderr"), &mut stderr)
        .expect("stderr");
    assert!(!status.success(), "{stderr}");
    let error = stderr
        .lines()
        .find(|l| l.contains("worker ws://"))
        .unwrap_or_else(|| panic!("no worker error in {stderr}"));
    assert!(error.contains(&format!("ws://127.0.0.1:{pb}")), "{error}");
    assert!(error.contains("checkpoints"), "{error}");
    assert!(error.contains("--resume"), "{error}");

    // The worker back on its port, and the run resumed.
    let (b, _) = worker(pb);
    let o = train(&cut, &remote, &["--resume"])
        .output()
        .expect("resume");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_close(&losses(&cut), &want, "resumed after a lost worker");

    drop((a, b));
    for d in [local, far, cut] {
        let _ = std::fs::remove_dir_all(d);
    }
}
