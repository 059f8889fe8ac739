//! Faults during a run (docs/limits.md, "Faults"), in process on the tiny
//! preset: a second writer on a live run's folder, a full disk mid-run, a
//! damaged checkpoint and feature cache, an output folder that is read-only
//! or removed mid-run. Every training run is in one test: runs in one
//! process share the flex device's seed, so two at once would not repeat
//! each other's losses.

mod common;

use common::StopInStage2;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};

use forefly_model::DeviceChoice;
use forefly_testkit::files::Scratch;
use forefly_train::{
    CHECKPOINTS_DIR, Devices, ENCODER_FILE, FEATURES_DIR, Flow, Observer, Phase, Progress,
    RunConfig, RunLock, Silent, TrainError, latest_checkpoint, train_and_evaluate,
    verify_checkpoint,
};

fn temp(name: &str) -> Scratch {
    Scratch::fresh(&format!("faults-{name}"))
}

fn config() -> RunConfig {
    common::short_run()
}

/// `(phase, step, loss)` of every training step in the log: what a resumed
/// run must repeat bit for bit.
fn losses(out: &Path) -> Vec<(String, u64, u64)> {
    common::log(out)
        .iter()
        .filter(|v| v["phase"] != "pretrain" && v.get("loss").is_some())
        .map(|v| {
            (
                v["phase"].as_str().expect("phase").to_string(),
                v["step"].as_u64().expect("step"),
                v["loss"].as_f64().expect("loss").to_bits(),
            )
        })
        .collect()
}

/// A tmpfs of `mib` MiB mounted on a fresh folder, unmounted when dropped;
/// `None` where mounting is not allowed (not root).
struct Tmpfs {
    dir: Scratch,
}

impl Tmpfs {
    fn mount(name: &str, options: &str) -> Option<Self> {
        let dir = Scratch::dir(name);
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", options, "tmpfs"])
            .arg(&*dir)
            .output()
            .is_ok_and(|o| o.status.success());
        ok.then_some(Self { dir })
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&*self.dir).status();
    }
}

/// Fills the file system of `dir` once the run has checkpointed stage 1
/// step 3: the next write (the log line of step 4) meets a full disk.
struct FillDisk {
    dir: PathBuf,
    filled: AtomicBool,
}

impl Observer for FillDisk {
    fn checkpointed(&self, progress: &Progress) -> Flow {
        if progress.phase == Phase::Stage1 && !self.filled.swap(true, Ordering::SeqCst) {
            use std::io::Write;
            let mut f = std::fs::File::create(self.dir.join("filler")).expect("filler");
            let block = vec![0u8; 1 << 16];
            while f.write_all(&block).is_ok() {}
            // The last partial block, byte by byte, until the disk is full.
            while f.write_all(&[0]).and_then(|()| f.flush()).is_ok() {}
        }
        Flow::Continue
    }
}

/// Removes the run folder at the first checkpoint.
struct RemoveFolder {
    out: PathBuf,
    done: AtomicBool,
}

impl Observer for RemoveFolder {
    fn checkpointed(&self, _progress: &Progress) -> Flow {
        if !self.done.swap(true, Ordering::SeqCst) {
            std::fs::remove_dir_all(&self.out).expect("remove the run folder");
        }
        Flow::Continue
    }
}

/// Asks the run to stop at the third step of stage 1 (as a SIGTERM does
/// through `cargo xtask`'s observer); the phases before ask too.
#[derive(Default)]
struct SignalAtStep3 {
    task: Mutex<String>,
    asked: Mutex<usize>,
}

impl Observer for SignalAtStep3 {
    fn task(&self, name: &str, _len: usize, _done: usize) {
        *self.task.lock().unwrap_or_else(|p| p.into_inner()) = name.to_owned();
    }
    fn stop_requested(&self) -> bool {
        if *self.task.lock().unwrap_or_else(|p| p.into_inner()) != "stage1" {
            return false;
        }
        let mut n = self.asked.lock().unwrap_or_else(|p| p.into_inner());
        *n += 1;
        *n == 3
    }
}

/// Asks the run to stop after the sixth unit of its pretraining (`ψ` and
/// the pixel detector train side by side: both halves must stop).
#[derive(Default)]
struct StopInPretraining {
    task: Mutex<String>,
    units: Mutex<usize>,
}

impl Observer for StopInPretraining {
    fn task(&self, name: &str, _len: usize, _done: usize) {
        *self.task.lock().unwrap_or_else(|p| p.into_inner()) = name.to_owned();
    }
    fn advance(&self, _status: Option<&str>) {
        if self
            .task
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .starts_with("pretrain")
        {
            *self.units.lock().unwrap_or_else(|p| p.into_inner()) += 1;
        }
    }
    fn stop_requested(&self) -> bool {
        *self.units.lock().unwrap_or_else(|p| p.into_inner()) >= 6
    }
}

#[test]
fn a_second_writer_on_a_live_run_folder_is_refused_naming_the_holder() {
    let devices = Devices::new(DeviceChoice::Flex).expect("flex");
    let out = temp("locked");
    let held = RunLock::acquire(&out).expect("lock");
    for resume in [false, true] {
        match train_and_evaluate(&config(), &devices, &out, resume, &Silent) {
            Err(e @ TrainError::RunLocked { .. }) => {
                let text = e.to_string();
                assert!(text.contains(&out.display().to_string()), "{text}");
                assert!(
                    text.contains(&format!("process {}", std::process::id())),
                    "{text}"
                );
            }
            other => panic!("expected RunLocked, got {:?}", other.map(|_| ())),
        }
    }
    assert!(!out.join("train.jsonl").exists(), "nothing was written");
    drop(held);
}

#[test]
fn a_read_only_output_folder_is_an_error_naming_it() {
    let devices = Devices::new(DeviceChoice::Flex).expect("flex");
    // Root writes through permission bits: a read-only mount where the test
    // may mount, else a folder without write permission.
    let (out, which) = match Tmpfs::mount("faults-ro", "ro,size=1m") {
        Some(fs) => (fs.dir.join("run"), Some(fs)),
        None => {
            let dir = Scratch::dir("faults-ro");
            let mut perm = std::fs::metadata(&*dir).expect("meta").permissions();
            perm.set_readonly(true);
            std::fs::set_permissions(&*dir, perm).expect("chmod");
            eprintln!("read-only: a folder without write permission (no tmpfs mount here)");
            (dir.join("run"), None)
        }
    };
    let e = train_and_evaluate(&config(), &devices, &out, false, &Silent)
        .map(|_| ())
        .expect_err("read-only");
    assert!(matches!(e, TrainError::Io { .. }), "{e}");
    assert!(e.to_string().contains(&out.display().to_string()), "{e}");
    drop(which);
}

#[test]
fn faults_mid_run_stop_it_cleanly_and_resume_repeats_the_losses() {
    let devices = Devices::new(DeviceChoice::Flex).expect("flex");
    let full = temp("full");
    train_and_evaluate(&config(), &devices, &full, false, &Silent).expect("run");
    let want = losses(&full);
    assert!(want.iter().any(|(p, _, _)| p == "stage2"), "{want:?}");

    // A stop request (a signal) at the third step: a checkpoint of that
    // step, then Interrupted; the resumed run repeats every loss.
    let signalled = temp("signalled");
    let e = train_and_evaluate(
        &config(),
        &devices,
        &signalled,
        false,
        &SignalAtStep3::default(),
    )
    .map(|_| ())
    .expect_err("stopped");
    assert!(
        matches!(
            e,
            TrainError::Interrupted {
                phase: Phase::Stage1,
                step: 3,
                ..
            }
        ),
        "{e}"
    );
    train_and_evaluate(&config(), &devices, &signalled, true, &Silent).expect("resume");
    assert_eq!(losses(&signalled), want, "resumed after a stop request");

    // A stop request while ψ and the detector pretrain side by side: both
    // stop, no encoder is saved, and the resumed run pretrains again and
    // repeats every loss.
    let early = temp("stopped-pretraining");
    let e = train_and_evaluate(
        &config(),
        &devices,
        &early,
        false,
        &StopInPretraining::default(),
    )
    .map(|_| ())
    .expect_err("stopped");
    match &e {
        TrainError::Stopped { during } => assert!(
            during.contains("ψ") || during.contains("detector") || during.contains("pretraining"),
            "{e}"
        ),
        other => panic!("expected Stopped, got {other}"),
    }
    assert!(!early.join(ENCODER_FILE).exists(), "no encoder saved");
    train_and_evaluate(&config(), &devices, &early, true, &Silent).expect("resume");
    assert_eq!(losses(&early), want, "resumed after a stop in pretraining");

    // A full disk in stage 1: an error naming the file and ENOSPC, the
    // step-3 checkpoint intact; with space again, --resume repeats the run.
    match Tmpfs::mount("faults-enospc", "size=256m") {
        None => eprintln!("disk full: skipped, mounting a tmpfs needs root"),
        Some(fs) => {
            eprintln!("disk full: a 256 MiB tmpfs filled mid-run");
            let out = fs.dir.join("run");
            let fill = FillDisk {
                dir: fs.dir.to_path_buf(),
                filled: AtomicBool::new(false),
            };
            let e = train_and_evaluate(&config(), &devices, &out, false, &fill)
                .map(|_| ())
                .expect_err("disk full");
            let text = e.to_string();
            assert!(text.contains(&out.display().to_string()), "{text}");
            assert!(text.contains("os error 28"), "not ENOSPC: {text}");
            let ckpt = out.join(CHECKPOINTS_DIR);
            let latest = latest_checkpoint(&ckpt).expect("pointer").expect("latest");
            verify_checkpoint(&latest).expect("the last checkpoint is whole");
            assert!(latest.ends_with("stage1-000003"), "{}", latest.display());
            let leftovers: Vec<_> = std::fs::read_dir(&ckpt)
                .expect("ls")
                .flatten()
                .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
                .collect();
            assert!(leftovers.is_empty(), "scratch folders left: {leftovers:?}");
            std::fs::remove_file(fs.dir.join("filler")).expect("free space");
            train_and_evaluate(&config(), &devices, &out, true, &Silent).expect("resume");
            assert_eq!(losses(&out), want, "resumed after a full disk");
        }
    }

    // Damaged files: the latest checkpoint corrupted (a flipped byte) and
    // one cached feature file truncated. The resumed run passes over the
    // checkpoint to the one before, rebuilds the cache, and says both.
    let cut = temp("damaged");
    let stop = StopInStage2::default();
    train_and_evaluate(&config(), &devices, &cut, false, &stop)
        .map(|_| ())
        .expect_err("stopped in stage 2");
    let ckpt = cut.join(CHECKPOINTS_DIR);
    let latest = latest_checkpoint(&ckpt).expect("pointer").expect("latest");
    let pack = latest.join("train.bpk");
    let mut bytes = std::fs::read(&pack).expect("pack");
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x40;
    std::fs::write(&pack, &bytes).expect("corrupt");
    let e = verify_checkpoint(&latest).expect_err("damaged");
    assert!(e.to_string().contains("train.bpk"), "{e}");
    let feature = std::fs::read_dir(cut.join(FEATURES_DIR))
        .expect("features")
        .flatten()
        .map(|e| e.path())
        .find(|p| p.extension().is_some_and(|x| x == "safetensors"))
        .expect("a feature file");
    let len = std::fs::metadata(&feature).expect("meta").len();
    std::fs::OpenOptions::new()
        .write(true)
        .open(&feature)
        .and_then(|f| f.set_len(len / 2))
        .expect("truncate");
    let notes = StopInStage2 {
        stopped: AtomicBool::new(true),
        ..StopInStage2::default()
    };
    train_and_evaluate(&config(), &devices, &cut, true, &notes).expect("resume");
    let said = notes.notes.lock().expect("notes").join("\n");
    assert!(said.contains("passing over a damaged checkpoint"), "{said}");
    assert!(said.contains("train.bpk"), "{said}");
    assert!(
        said.contains("damaged") && said.contains("rebuilding"),
        "{said}"
    );
    assert_eq!(losses(&cut), want, "resumed over damaged files");
    let pretraining = |out: &Path| {
        common::log(out)
            .iter()
            .filter(|v| v["phase"] == "pretrain")
            .count()
    };
    assert_eq!(
        pretraining(&cut),
        pretraining(&full),
        "the rebuilt cache's pretraining is logged once"
    );

    // `latest` naming a folder that is gone, every other checkpoint gone
    // too: an error naming it, not a fresh start over the folder.
    std::fs::write(ckpt.join("latest"), b"stage2-999999").expect("pointer");
    for e in std::fs::read_dir(&ckpt).expect("ls").flatten() {
        if e.path().is_dir() {
            std::fs::remove_dir_all(e.path()).expect("rm");
        }
    }
    let e = train_and_evaluate(&config(), &devices, &cut, true, &Silent)
        .map(|_| ())
        .expect_err("no checkpoint to resume");
    assert!(e.to_string().contains("stage2-999999"), "{e}");

    // The run folder removed mid-run: an error naming a path inside it at
    // the next checkpoint, no panic.
    let gone = temp("vanished");
    let remove = RemoveFolder {
        out: gone.to_path_buf(),
        done: AtomicBool::new(false),
    };
    let e = train_and_evaluate(&config(), &devices, &gone, false, &remove)
        .map(|_| ())
        .expect_err("vanished");
    assert!(e.to_string().contains(&gone.display().to_string()), "{e}");
}
