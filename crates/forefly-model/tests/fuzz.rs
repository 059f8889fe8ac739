//! Fuzzing the model's readers (issue 14): a Hugging Face `config.json`,
//! a checkpoint's `config.json`, and the safetensors files of both, as
//! arbitrary bytes and as mutations of valid files. No input panics or
//! allocates past the bound; what loads is valid.

use forefly_testkit::files::Scratch;
use std::path::Path;

use forefly_model::{
    DeviceChoice, ForeFlyConfig, LlamaConfig, ModelError, load_llama, load_weights, read_config,
    save_weights,
};
use forefly_testkit::fuzz::{ALLOCATION_BOUND, CASES, PeakAlloc, hostile, largest_allocation};
use proptest::prelude::*;
use proptest::test_runner::TestRunner;

#[global_allocator]
static ALLOC: PeakAlloc = PeakAlloc;

fn scratch(name: &str) -> Scratch {
    Scratch::dir(&format!("model-fuzz-{name}"))
}

fn llama_fixture(name: &str) -> Scratch {
    let from = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/llama-tiny");
    let dir = scratch(name);
    for f in ["config.json", "model.safetensors"] {
        std::fs::copy(from.join(f), dir.join(f)).expect("copy");
    }
    dir
}

fn runner() -> TestRunner {
    TestRunner::new(ProptestConfig {
        cases: CASES,
        failure_persistence: None,
        ..ProptestConfig::default()
    })
}

/// Fuzzes `path` (restored after each case) with `read`, checking the
/// allocation bound; `ok` judges what was read.
fn fuzz_file<T>(path: &Path, read: impl Fn() -> forefly_model::Result<T>, ok: impl Fn(&T) -> bool) {
    let valid = std::fs::read(path).expect("read");
    runner()
        .run(&hostile(valid.clone()), |bytes| {
            std::fs::write(path, &bytes).expect("write");
            let (out, peak) = largest_allocation(&read);
            std::fs::write(path, &valid).expect("restore");
            prop_assert!(peak <= ALLOCATION_BOUND, "an allocation of {peak} bytes");
            if let Ok(v) = out {
                prop_assert!(ok(&v));
            }
            Ok(())
        })
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
}

#[test]
fn hugging_face_configs() {
    let dir = llama_fixture("hf-config");
    let path = dir.join("config.json");
    fuzz_file(
        &path,
        || LlamaConfig::from_hf_json(&path),
        |c| c.check().is_ok(),
    );
}

#[test]
fn hugging_face_weights() {
    let dir = llama_fixture("hf-weights");
    let device = DeviceChoice::Flex.device().expect("flex");
    fuzz_file(
        &dir.join("model.safetensors"),
        || load_llama(&dir, &device),
        |_| true,
    );
}

#[test]
fn checkpoint_configs() {
    let dir = scratch("config");
    let path = dir.join("config.json");
    let text = serde_json::to_string_pretty(&ForeFlyConfig::tiny()).expect("json");
    std::fs::write(&path, text).expect("write");
    fuzz_file(&path, || read_config(&path), |c| c.check_size(1).is_ok());
}

#[test]
fn checkpoint_weights() {
    let dir = scratch("weights");
    let path = dir.join("model.safetensors");
    let device = DeviceChoice::Flex.device().expect("flex");
    let model = ForeFlyConfig::tiny().init(&device).expect("tiny");
    save_weights(&model, &path).expect("save");
    fuzz_file(&path, || load_weights(model.clone(), &path), |_| true);
}

#[test]
fn a_checkpoint_holding_nan_is_refused_naming_the_tensor() {
    let dir = scratch("nan");
    let path = dir.join("model.safetensors");
    let device = DeviceChoice::Flex.device().expect("flex");
    let model = ForeFlyConfig::tiny().init(&device).expect("tiny");
    save_weights(&model, &path).expect("save");
    let mut bytes = std::fs::read(&path).expect("read");
    let n = u64::from_le_bytes(bytes[..8].try_into().expect("8 bytes")) as usize;
    // The last value of the data section (of whichever tensor is last).
    let at = bytes.len() - 4;
    bytes[at..].copy_from_slice(&f32::NAN.to_le_bytes());
    assert!(at > 8 + n);
    std::fs::write(&path, &bytes).expect("write");
    match load_weights(model, &path) {
        Err(ModelError::NonFiniteWeight { key, value, .. }) => {
            assert!(value.is_nan() && !key.is_empty(), "{key}");
        }
        other => panic!("expected NonFiniteWeight, got {:?}", other.map(|_| ())),
    }
}
