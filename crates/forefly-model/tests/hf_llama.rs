//! The Llama decoder against Hugging Face transformers' logits on committed
//! tiny checkpoints (made by `scripts/make_llama_fixture.py`), on flex and
//! ndarray; and every malformed checkpoint is a typed error.

use forefly_testkit::files::Scratch;
use std::path::{Path, PathBuf};

use forefly_model::{DeviceChoice, LlamaConfig, ModelError, load_llama};
use serde_json::Value;

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures")
}

fn reference(model: &str) -> (Vec<i64>, Vec<Vec<f32>>) {
    let v: Value = serde_json::from_str(
        &std::fs::read_to_string(fixtures().join("logits.json")).expect("fixture"),
    )
    .expect("json");
    let m = &v[model];
    let tokens = m["tokens"]
        .as_array()
        .expect("tokens")
        .iter()
        .map(|t| t.as_i64().expect("id"))
        .collect();
    let logits = m["logits"]
        .as_array()
        .expect("rows")
        .iter()
        .map(|r| {
            r.as_array()
                .expect("row")
                .iter()
                .map(|x| x.as_f64().expect("f") as f32)
                .collect()
        })
        .collect();
    (tokens, logits)
}

fn max_abs_diff(a: &[Vec<f32>], b: &[Vec<f32>]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .flat_map(|(x, y)| {
            assert_eq!(x.len(), y.len());
            x.iter().zip(y).map(|(p, q)| (p - q).abs())
        })
        .fold(0.0, f32::max)
}

#[test]
fn logits_match_transformers_on_every_fixture_and_cpu_backend() {
    for (dir, name) in [
        ("llama-tiny", "llama-tiny"),
        ("llama-tiny-sharded", "llama-tiny"),
        ("llama-tied", "llama-tied"),
    ] {
        let (tokens, want) = reference(name);
        for choice in [DeviceChoice::Flex, DeviceChoice::Ndarray] {
            let device = choice.device().expect("cpu device");
            let (_, model) = load_llama(&fixtures().join(dir), &device).expect("loads");
            let got = model.token_logits(&tokens, &device).expect("forward");
            let d = max_abs_diff(&got, &want);
            assert!(d < 1e-4, "{dir} on {choice}: max |Δ| = {d}");
        }
    }
}

#[test]
fn config_json_is_parsed_in_both_layouts() {
    let cfg = LlamaConfig::from_hf_json(&fixtures().join("llama-tiny/config.json")).expect("valid");
    assert_eq!(
        (
            cfg.vocab_size,
            cfg.d_model,
            cfg.n_layers,
            cfg.n_heads,
            cfg.n_kv_heads,
            cfg.d_ff,
            cfg.head_dim
        ),
        (128, 32, 2, 4, 2, 64, 8)
    );
    assert_eq!(cfg.rope_theta, 10000.0);
    let dir = temp("oldcfg");
    // Llama-2 style: rope_theta absent, no head_dim, no num_key_value_heads.
    std::fs::write(
        dir.join("config.json"),
        r#"{"vocab_size": 10, "hidden_size": 8, "intermediate_size": 16, "num_hidden_layers": 1, "num_attention_heads": 2, "rms_norm_eps": 1e-6}"#,
    )
    .expect("write");
    let cfg = LlamaConfig::from_hf_json(&dir.join("config.json")).expect("valid");
    assert_eq!(
        (cfg.n_kv_heads, cfg.head_dim, cfg.rope_theta),
        (2, 4, 10000.0)
    );
    std::fs::write(
        dir.join("config.json"),
        r#"{"vocab_size": 10, "hidden_size": 8}"#,
    )
    .expect("write");
    assert!(
        matches!(LlamaConfig::from_hf_json(&dir.join("config.json")), Err(ModelError::ConfigField { field, .. }) if field == "num_attention_heads")
    );
    std::fs::write(dir.join("config.json"), r#"{"vocab_size": 10, "hidden_size": 8, "intermediate_size": 16, "num_hidden_layers": 1, "num_attention_heads": 2, "rope_scaling": {"rope_type": "yarn"}}"#).expect("write");
    assert!(
        matches!(LlamaConfig::from_hf_json(&dir.join("config.json")), Err(ModelError::ConfigField { field, .. }) if field == "rope_scaling")
    );
    // Relations between fields are checked too, and name the file and
    // the key as the file spells it.
    std::fs::write(dir.join("config.json"), r#"{"vocab_size": 10, "hidden_size": 8, "intermediate_size": 16, "num_hidden_layers": 1, "num_attention_heads": 2, "num_key_value_heads": 3}"#).expect("write");
    assert!(
        matches!(LlamaConfig::from_hf_json(&dir.join("config.json")), Err(ModelError::ConfigField { path, field, .. }) if field == "num_key_value_heads" && path == dir.join("config.json"))
    );
}

fn temp(name: &str) -> Scratch {
    Scratch::dir(&format!("model-{name}"))
}

/// A copy of the tiny checkpoint whose weights file is replaced by `bytes`.
fn with_weights(name: &str, bytes: &[u8]) -> Scratch {
    let d = temp(name);
    std::fs::copy(
        fixtures().join("llama-tiny/config.json"),
        d.join("config.json"),
    )
    .expect("copy");
    std::fs::write(d.join("model.safetensors"), bytes).expect("write");
    d
}

fn rewrite(
    f: impl Fn(
        &str,
        safetensors::tensor::TensorView<'_>,
    ) -> Option<(String, safetensors::Dtype, Vec<usize>, Vec<u8>)>,
) -> Vec<u8> {
    let bytes = std::fs::read(fixtures().join("llama-tiny/model.safetensors")).expect("read");
    let st = safetensors::SafeTensors::deserialize(&bytes).expect("valid");
    let owned: Vec<(String, safetensors::Dtype, Vec<usize>, Vec<u8>)> = st
        .tensors()
        .into_iter()
        .filter_map(|(n, t)| f(&n, t))
        .collect();
    let views: Vec<(String, safetensors::tensor::TensorView<'_>)> = owned
        .iter()
        .map(|(n, d, s, b)| {
            (
                n.clone(),
                safetensors::tensor::TensorView::new(*d, s.clone(), b).expect("view"),
            )
        })
        .collect();
    safetensors::serialize(views, None).expect("serialize")
}

#[test]
fn malformed_checkpoints_are_typed_errors() {
    let device = DeviceChoice::Flex.device().expect("flex");
    let good = std::fs::read(fixtures().join("llama-tiny/model.safetensors")).expect("read");
    // Truncated.
    let d = with_weights("truncated", &good[..good.len() / 2]);
    assert!(matches!(
        load_llama(&d, &device),
        Err(ModelError::Safetensors { .. })
    ));
    // A header length of 2^60 bytes: refused, not allocated.
    let mut hostile = (1u64 << 60).to_le_bytes().to_vec();
    hostile.extend_from_slice(b"{}");
    let d = with_weights("hostile", &hostile);
    assert!(matches!(
        load_llama(&d, &device),
        Err(ModelError::Safetensors { .. })
    ));
    // Missing key.
    let bytes = rewrite(|n, t| {
        (n != "model.norm.weight").then(|| {
            (
                n.to_owned(),
                t.dtype(),
                t.shape().to_vec(),
                t.data().to_vec(),
            )
        })
    });
    let d = with_weights("missing", &bytes);
    assert!(
        matches!(load_llama(&d, &device), Err(ModelError::MissingWeight { key, .. }) if key == "model.norm.weight")
    );
    // Wrong dtype.
    let bytes = rewrite(|n, t| {
        Some(if n == "model.norm.weight" {
            (
                n.to_owned(),
                safetensors::Dtype::I32,
                t.shape().to_vec(),
                t.data().to_vec(),
            )
        } else {
            (
                n.to_owned(),
                t.dtype(),
                t.shape().to_vec(),
                t.data().to_vec(),
            )
        })
    });
    let d = with_weights("dtype", &bytes);
    assert!(
        matches!(load_llama(&d, &device), Err(ModelError::WeightDtype { key, .. }) if key == "model.norm.weight")
    );
    // A NaN weight: refused at load, naming the tensor and the index.
    let bytes = rewrite(|n, t| {
        let mut data = t.data().to_vec();
        if n == "model.norm.weight" {
            match t.dtype() {
                safetensors::Dtype::F32 => data[8..12].copy_from_slice(&f32::NAN.to_le_bytes()),
                safetensors::Dtype::F16 => data[4..6].copy_from_slice(&0x7e00u16.to_le_bytes()),
                _ => data[4..6].copy_from_slice(&0x7fc0u16.to_le_bytes()),
            }
        }
        Some((n.to_owned(), t.dtype(), t.shape().to_vec(), data))
    });
    let d = with_weights("nan", &bytes);
    let err = load_llama(&d, &device).map(|_| ()).expect_err("nan weight");
    assert!(
        matches!(&err, ModelError::NonFiniteWeight { key, index: 2, value, .. } if key == "model.norm.weight" && value.is_nan()),
        "{err}"
    );
    assert!(err.to_string().contains("model.norm.weight"), "{err}");
    // Shape mismatch: a transposed q_proj.
    let bytes = rewrite(|n, t| {
        let mut s = t.shape().to_vec();
        if n == "model.layers.0.self_attn.k_proj.weight" {
            s.reverse();
        }
        Some((n.to_owned(), t.dtype(), s, t.data().to_vec()))
    });
    let d = with_weights("shape", &bytes);
    assert!(matches!(
        load_llama(&d, &device),
        Err(ModelError::WeightShape { key, expected, got, .. })
            if key == "model.layers.0.self_attn.k_proj.weight" && expected == [16, 32] && got == [32, 16]
    ));
    // Missing files.
    assert!(matches!(
        load_llama(&temp("empty"), &device),
        Err(ModelError::Io { .. })
    ));
    // Bad tokens.
    let (_, model) = load_llama(&fixtures().join("llama-tiny"), &device).expect("loads");
    assert!(matches!(
        model.token_logits(&[1, 128], &device),
        Err(ModelError::TokenOutOfRange {
            index: 1,
            id: 128,
            ..
        })
    ));
    assert!(matches!(
        model.token_logits(&vec![1; 65], &device),
        Err(ModelError::SequenceTooLong { len: 65, max: 64 })
    ));
}

#[test]
fn padding_keys_does_not_change_unpadded_positions() {
    use burn::tensor::{Bool, Int, Tensor, TensorData};
    let device = DeviceChoice::Flex.device().expect("flex");
    let (_, model) = load_llama(&fixtures().join("llama-tiny"), &device).expect("loads");
    let tokens = [3i64, 8, 1, 4];
    let short = model.token_logits(&tokens, &device).expect("forward");
    // The same four tokens followed by two padded positions.
    let ids =
        Tensor::<2, Int>::from_data(TensorData::new(vec![3i64, 8, 1, 4, 0, 0], [1, 6]), &device);
    let pad = Tensor::<2, Bool>::from_data(
        TensorData::new(vec![false, false, false, false, true, true], [1, 6]),
        &device,
    );
    let hidden = model.forward_embeddings(model.embed(ids), Some(pad));
    let logits: Vec<f32> = model
        .logits(hidden)
        .into_data()
        .convert::<f32>()
        .try_to_vec()
        .expect("f32");
    let long: Vec<Vec<f32>> = logits.chunks(128).take(4).map(<[f32]>::to_vec).collect();
    assert!(max_abs_diff(&short, &long) < 1e-5);
}
