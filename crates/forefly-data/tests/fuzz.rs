//! Fuzzing the readers (issue 14): gen-data's `episode.json` and
//! `frames.safetensors`, TravelUAV's `merged_data.json`, `mark.json` and
//! PNG frames, each as arbitrary bytes and as mutations of the valid file.
//! No input panics or allocates past the bound; what reads is valid.

use std::path::{Path, PathBuf};

use forefly_data::{decode_png_rgb, read_episode, read_traveluav, write_episode};
use forefly_metrics::Split;
use forefly_testkit::files::{Scratch, copy_tree};
use forefly_testkit::fuzz::{ALLOCATION_BOUND, CASES, PeakAlloc, hostile, largest_allocation};
use proptest::prelude::*;

#[global_allocator]
static ALLOC: PeakAlloc = PeakAlloc;

fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../datasets/traveluav-fixture/ModularPark/traj_0001")
}

/// A scratch copy of the TravelUAV fixture, one per test.
fn traveluav_copy(name: &str) -> Scratch {
    let dir = Scratch::dir(&format!("fuzz-{name}")).within("traj_0001");
    copy_tree(&fixture(), &dir);
    dir
}

/// A scratch gen-data episode folder (the fixture, written in our format).
fn episode_copy(name: &str) -> Scratch {
    let ep = read_traveluav(&fixture(), Split::UnseenMap).expect("fixture reads");
    let dir = Scratch::dir(&format!("fuzz-{name}")).within(&ep.meta.id);
    write_episode(&dir, &ep).expect("write");
    dir
}

fn config() -> ProptestConfig {
    ProptestConfig {
        cases: CASES,
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

/// Writes `bytes` to `file` under `dir` and runs `read` with the
/// allocation bound checked; the file is restored afterwards.
fn with_file<T>(dir: &Path, file: &str, valid: &[u8], bytes: &[u8], read: impl FnOnce() -> T) -> T {
    std::fs::write(dir.join(file), bytes).expect("write");
    let (out, peak) = largest_allocation(read);
    std::fs::write(dir.join(file), valid).expect("restore");
    assert!(
        peak <= ALLOCATION_BOUND,
        "{file}: an allocation of {peak} bytes"
    );
    out
}

#[test]
fn gen_data_episode_files() {
    let dir = episode_copy("episode");
    for file in ["episode.json", "frames.safetensors"] {
        let valid = std::fs::read(dir.join(file)).expect("read");
        let mut runner = proptest::test_runner::TestRunner::new(config());
        runner
            .run(&hostile(valid.clone()), |bytes| {
                if let Ok(ep) = with_file(&dir, file, &valid, &bytes, || read_episode(&dir)) {
                    prop_assert!(ep.meta.validate(&dir.join("episode.json")).is_ok());
                }
                Ok(())
            })
            .unwrap_or_else(|e| panic!("{file}: {e}"));
    }
}

#[test]
fn traveluav_files() {
    let dir = traveluav_copy("traveluav");
    for file in ["merged_data.json", "mark.json", "frontcamera/000001.png"] {
        let valid = std::fs::read(dir.join(file)).expect("read");
        let mut runner = proptest::test_runner::TestRunner::new(config());
        runner
            .run(&hostile(valid.clone()), |bytes| {
                if let Ok(ep) = with_file(&dir, file, &valid, &bytes, || {
                    read_traveluav(&dir, Split::UnseenMap)
                }) {
                    prop_assert!(!ep.meta.poses.is_empty());
                }
                Ok(())
            })
            .unwrap_or_else(|e| panic!("{file}: {e}"));
    }
}

#[test]
fn png_frames() {
    let dir = traveluav_copy("png");
    let file = "downcamera/000000.png";
    let valid = std::fs::read(dir.join(file)).expect("read");
    let mut runner = proptest::test_runner::TestRunner::new(config());
    runner
        .run(&hostile(valid.clone()), |bytes| {
            let path = dir.join(file);
            if let Ok((w, h, rgb)) = with_file(&dir, file, &valid, &bytes, || decode_png_rgb(&path))
            {
                prop_assert_eq!(rgb.len(), w * h * 3);
            }
            Ok(())
        })
        .unwrap_or_else(|e| panic!("{file}: {e}"));
}
