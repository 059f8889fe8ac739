//! Whole-model safetensors checkpoints: identical outputs after reload,
//! PyTorch layout, and hostile or mismatched files as typed errors.

mod common;

use forefly_testkit::files::Scratch;
use std::collections::HashMap;
use std::path::Path;

use burn::tensor::Device;
use common::{input, max_diff};
use forefly_model::{
    CONFIG_FILE, DeviceChoice, ForeFly, ForeFlyConfig, HeadVariant, ModelError, WEIGHTS_FILE,
    load_checkpoint, load_weights, save_checkpoint, save_weights,
};
use safetensors::{Dtype, SafeTensors};

fn temp(name: &str) -> Scratch {
    Scratch::dir(&format!("model-ckpt-{name}"))
}

fn model(cfg: &ForeFlyConfig, seed: u64, device: &Device) -> ForeFly {
    device.seed(seed);
    cfg.init(device).expect("valid")
}

fn assert_same_outputs(a: &ForeFly, b: &ForeFly, device: &Device) {
    let x = input(2, 5, 2, 3, 1, device);
    let (p, q) = (a.forward(x.clone()), b.forward(x));
    assert_eq!(max_diff(p.z_proximal, q.z_proximal), 0.0);
    assert_eq!(max_diff(p.z_route, q.z_route), 0.0);
    assert_eq!(max_diff(p.action.direction, q.action.direction), 0.0);
    assert_eq!(max_diff(p.action.magnitude, q.action.magnitude), 0.0);
}

/// Every tensor of a safetensors file, as (dtype, shape, bytes).
fn tensors(path: &Path) -> Vec<(String, Dtype, Vec<usize>, Vec<u8>)> {
    let bytes = std::fs::read(path).expect("read");
    let st = SafeTensors::deserialize(&bytes).expect("valid");
    let mut out: Vec<_> = st
        .tensors()
        .into_iter()
        .map(|(k, v)| (k, v.dtype(), v.shape().to_vec(), v.data().to_vec()))
        .collect();
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

fn write(path: &Path, ts: &[(String, Dtype, Vec<usize>, Vec<u8>)]) {
    let views: Vec<(String, safetensors::tensor::TensorView<'_>)> = ts
        .iter()
        .map(|(k, d, s, b)| {
            (
                k.clone(),
                safetensors::tensor::TensorView::new(*d, s.clone(), b).expect("view"),
            )
        })
        .collect();
    safetensors::serialize_to_file(views, None::<HashMap<String, String>>, path).expect("write");
}

#[test]
fn a_reloaded_model_gives_identical_outputs() {
    let device = DeviceChoice::Flex.device().expect("flex");
    let cfg = ForeFlyConfig::tiny();
    let dir = temp("roundtrip");
    let a = model(&cfg, 1, &device);
    save_weights(&a, &dir.join(WEIGHTS_FILE)).expect("save");
    let fresh = model(&cfg, 2, &device);
    // Differently initialised before loading...
    let x = input(1, 4, 0, 2, 0, &device);
    assert!(max_diff(a.forward(x.clone()).z_route, fresh.forward(x).z_route) > 1e-3);
    // ... identical after.
    let b = load_weights(fresh, &dir.join(WEIGHTS_FILE)).expect("load");
    assert_same_outputs(&a, &b, &device);
    // Saving again over the file works (atomic replace) and is byte-identical.
    let first = tensors(&dir.join(WEIGHTS_FILE));
    save_weights(&b, &dir.join(WEIGHTS_FILE)).expect("save again");
    let second = tensors(&dir.join(WEIGHTS_FILE));
    assert_eq!(first.len(), second.len());
    for (p, q) in first.iter().zip(&second) {
        assert_eq!((&p.0, p.1, &p.2), (&q.0, q.1, &q.2));
        assert!(p.3 == q.3, "`{}` differs after a reload", p.0);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn checkpoint_folders_keep_the_config_and_the_ablation() {
    let device = DeviceChoice::Flex.device().expect("flex");
    let cfg = ForeFlyConfig::tiny()
        .with_priming(false)
        .with_head(HeadVariant::DirectDualFuture);
    let dir = temp("folder");
    let a = model(&cfg, 3, &device);
    save_checkpoint(&dir, &cfg, &a).expect("save");
    let (cfg2, b) = load_checkpoint(&dir, &device).expect("load");
    assert_eq!(
        serde_json::to_value(&cfg).expect("json"),
        serde_json::to_value(&cfg2).expect("json")
    );
    assert_same_outputs(&a, &b, &device);
    // No scratch files left behind.
    let names: Vec<String> = std::fs::read_dir(&dir)
        .expect("dir")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names.len(), 2, "{names:?}");
    // A corrupt config names its file.
    std::fs::write(dir.join(CONFIG_FILE), "{\"llm\": ").expect("write");
    assert!(matches!(
        load_checkpoint(&dir, &device),
        Err(ModelError::Json { path, .. }) if path == dir.join(CONFIG_FILE)
    ));
    // So does a config that parses but is invalid.
    let mut bad = serde_json::to_value(&cfg).expect("json");
    bad["visual"]["d_model"] = serde_json::json!(cfg.llm.d_model + 1);
    std::fs::write(dir.join(CONFIG_FILE), bad.to_string()).expect("write");
    assert!(matches!(
        load_checkpoint(&dir, &device),
        Err(ModelError::ConfigField { path, field, .. })
            if path == dir.join(CONFIG_FILE) && field == "visual.d_model"
    ));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_file_is_in_pytorch_layout_with_documented_keys() {
    let device = DeviceChoice::Flex.device().expect("flex");
    let dir = temp("layout");
    let path = dir.join(WEIGHTS_FILE);
    save_weights(&model(&ForeFlyConfig::tiny(), 4, &device), &path).expect("save");
    let ts = tensors(&path);
    let shape = |k: &str| -> Vec<usize> {
        ts.iter()
            .find(|t| t.0 == k)
            .unwrap_or_else(|| {
                panic!(
                    "no `{k}` in {:?}",
                    ts.iter().map(|t| &t.0).collect::<Vec<_>>()
                )
            })
            .2
            .clone()
    };
    // tiny: vocab 512, d 32, MLP 64, 4 heads of 8, 2 KV heads.
    assert_eq!(shape("llm.embed_tokens.weight"), [512, 32]);
    // torch.nn.Linear keeps [out, in].
    assert_eq!(shape("llm.layers.0.mlp.gate_proj.weight"), [64, 32]);
    assert_eq!(shape("llm.layers.0.mlp.down_proj.weight"), [32, 64]);
    assert_eq!(shape("llm.layers.1.self_attn.k_proj.weight"), [16, 32]);
    assert_eq!(shape("llm.norm.weight"), [32]);
    assert_eq!(shape("action_queries"), [4, 32]);
    assert_eq!(shape("g.weight"), [32, 32]);
    assert!(ts.iter().all(|t| t.1 == Dtype::F32));
    let bytes = std::fs::read(&path).expect("read");
    let (_, meta) = SafeTensors::read_metadata(&bytes).expect("header");
    assert_eq!(
        meta.metadata()
            .as_ref()
            .and_then(|m| m.get("format"))
            .map(String::as_str),
        Some("pt")
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn hostile_and_mismatched_files_are_typed_errors() {
    let device = DeviceChoice::Flex.device().expect("flex");
    let cfg = ForeFlyConfig::tiny();
    let dir = temp("hostile");
    let good = dir.join("good.safetensors");
    save_weights(&model(&cfg, 5, &device), &good).expect("save");
    let fresh = || model(&cfg, 6, &device);
    let bytes = std::fs::read(&good).expect("read");

    let missing = dir.join("none.safetensors");
    assert!(
        matches!(load_weights(fresh(), &missing), Err(ModelError::Io { path, .. }) if path == missing)
    );

    let truncated = dir.join("truncated.safetensors");
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).expect("write");
    assert!(
        matches!(load_weights(fresh(), &truncated), Err(ModelError::Safetensors { path, .. }) if path == truncated)
    );

    // A header length of 2^60 bytes must not be allocated.
    let huge = dir.join("huge.safetensors");
    let mut h = (1u64 << 60).to_le_bytes().to_vec();
    h.extend_from_slice(b"{}");
    std::fs::write(&huge, &h).expect("write");
    assert!(matches!(
        load_weights(fresh(), &huge),
        Err(ModelError::Safetensors { .. })
    ));

    let garbage = dir.join("garbage.safetensors");
    std::fs::write(&garbage, b"not a safetensors file at all").expect("write");
    assert!(matches!(
        load_weights(fresh(), &garbage),
        Err(ModelError::Safetensors { .. })
    ));

    let ts = tensors(&good);
    let key = "llm.layers.0.mlp.gate_proj.weight";

    // Wrong dtype: the same tensor as F64.
    let as_f64: Vec<_> = ts
        .iter()
        .map(|t| {
            if t.0 == key {
                let wide: Vec<u8> =
                    t.3.chunks_exact(4)
                        .flat_map(|c| {
                            f64::from(f32::from_le_bytes([c[0], c[1], c[2], c[3]])).to_le_bytes()
                        })
                        .collect();
                (t.0.clone(), Dtype::F64, t.2.clone(), wide)
            } else {
                t.clone()
            }
        })
        .collect();
    let f = dir.join("f64.safetensors");
    write(&f, &as_f64);
    let e = load_weights(fresh(), &f).expect_err("f64");
    assert!(
        matches!(&e, ModelError::WeightDtype { key: k, .. } if k.ends_with("gate_proj.weight")),
        "{e}"
    );

    // Wrong shape: the tensor transposed.
    let transposed: Vec<_> = ts
        .iter()
        .map(|t| {
            if t.0 == key {
                (t.0.clone(), t.1, vec![t.2[1], t.2[0]], t.3.clone())
            } else {
                t.clone()
            }
        })
        .collect();
    let f = dir.join("shape.safetensors");
    write(&f, &transposed);
    let e = load_weights(fresh(), &f).expect_err("shape");
    assert!(
        matches!(&e, ModelError::WeightShape { key: k, expected, got, .. }
            if k == key && expected == &[64, 32] && got == &[32, 64]),
        "{e}"
    );

    // A missing tensor, and one the model does not have.
    let fewer: Vec<_> = ts.iter().filter(|t| t.0 != key).cloned().collect();
    let f = dir.join("fewer.safetensors");
    write(&f, &fewer);
    assert!(
        matches!(load_weights(fresh(), &f), Err(ModelError::MissingWeight { key: k, .. }) if k == key)
    );
    let mut more = ts.clone();
    more.push(("extra.weight".into(), Dtype::F32, vec![1], vec![0; 4]));
    let f = dir.join("more.safetensors");
    write(&f, &more);
    assert!(
        matches!(load_weights(fresh(), &f), Err(ModelError::UnexpectedWeight { key: k, .. }) if k == "extra.weight")
    );

    // The checkpoint of another preset.
    let small = ForeFlyConfig::small();
    let e = load_weights(model(&small, 7, &device), &good).expect_err("other preset");
    assert!(
        matches!(
            e,
            ModelError::WeightShape { .. } | ModelError::MissingWeight { .. }
        ),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
