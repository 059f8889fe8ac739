//! Loading Hugging Face Llama checkpoints: `config.json` plus
//! `model.safetensors`, or shards listed in `model.safetensors.index.json`.
//! Weights may be F32, F16 or BF16 (converted to f32). Linear weights are
//! stored `[out, in]` by PyTorch and `[in, out]` by burn, so they are
//! transposed here; every key the architecture needs must be present with the
//! right shape, and any other problem is a typed error naming file and key.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use burn::module::Param;
use burn::nn::Linear;
use burn::tensor::{Device, Tensor, TensorData};
use safetensors::SafeTensors;
use safetensors::tensor::Dtype;
use serde_json::Value;

use crate::error::{ModelError, Result};
use crate::llama::Llama;
use crate::llama_config::LlamaConfig;

/// The checkpoint files of a model folder, by key.
struct Checkpoint {
    /// file -> bytes
    files: BTreeMap<PathBuf, Vec<u8>>,
    /// key -> file
    index: BTreeMap<String, PathBuf>,
}

impl Checkpoint {
    fn open(dir: &Path) -> Result<Self> {
        let read = |p: &Path| {
            forefly_metrics::read_regular_binary(p).map_err(|source| ModelError::Io {
                path: p.into(),
                source,
            })
        };
        let index_path = dir.join("model.safetensors.index.json");
        let shards: Vec<PathBuf> = if index_path.exists() {
            let text = forefly_metrics::read_regular_text(&index_path).map_err(|source| {
                ModelError::Io {
                    path: index_path.clone(),
                    source,
                }
            })?;
            let v: Value =
                forefly_metrics::parse_json_strict(&text).map_err(|e| ModelError::Json {
                    path: index_path.clone(),
                    message: e.to_string(),
                })?;
            let map = v
                .get("weight_map")
                .and_then(Value::as_object)
                .ok_or_else(|| ModelError::ConfigField {
                    path: index_path.clone(),
                    field: "weight_map".into(),
                    reason: "missing or not an object".into(),
                })?;
            let mut files: Vec<PathBuf> = Vec::new();
            for (key, file) in map {
                let name = file
                    .as_str()
                    .filter(|f| !f.contains(['/', '\\']) && !f.starts_with('.'))
                    .ok_or_else(|| ModelError::ConfigField {
                        path: index_path.clone(),
                        field: format!("weight_map.{key}"),
                        reason: "not a file name".into(),
                    })?;
                let p = dir.join(name);
                if !files.contains(&p) {
                    files.push(p);
                }
            }
            files
        } else {
            vec![dir.join("model.safetensors")]
        };
        let mut files = BTreeMap::new();
        let mut index = BTreeMap::new();
        for p in shards {
            let bytes = read(&p)?;
            let st = SafeTensors::deserialize(&bytes).map_err(|e| ModelError::Safetensors {
                path: p.clone(),
                message: e.to_string(),
            })?;
            for name in st.names() {
                index.insert(name.to_string(), p.clone());
            }
            files.insert(p, bytes);
        }
        Ok(Self { files, index })
    }

    /// The tensor `key` as f32 with its shape.
    fn get(&self, key: &str, dir: &Path) -> Result<(Vec<f32>, Vec<usize>, PathBuf)> {
        let path = self
            .index
            .get(key)
            .ok_or_else(|| ModelError::MissingWeight {
                key: key.into(),
                path: dir.into(),
            })?;
        let bytes = &self.files[path];
        let st = SafeTensors::deserialize(bytes).map_err(|e| ModelError::Safetensors {
            path: path.clone(),
            message: e.to_string(),
        })?;
        let t = st.tensor(key).map_err(|e| ModelError::Safetensors {
            path: path.clone(),
            message: e.to_string(),
        })?;
        let data = t.data();
        let values: Vec<f32> = match t.dtype() {
            Dtype::F32 => data
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect(),
            Dtype::F16 => data
                .chunks_exact(2)
                .map(|c| half::f16::from_le_bytes([c[0], c[1]]).to_f32())
                .collect(),
            Dtype::BF16 => data
                .chunks_exact(2)
                .map(|c| half::bf16::from_le_bytes([c[0], c[1]]).to_f32())
                .collect(),
            other => {
                return Err(ModelError::WeightDtype {
                    path: path.clone(),
                    key: key.into(),
                    dtype: format!("{other:?}"),
                    expected: "F32, F16 or BF16".into(),
                });
            }
        };
        if let Some((index, &value)) = values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(ModelError::NonFiniteWeight {
                path: path.clone(),
                key: key.into(),
                index,
                value,
            });
        }
        Ok((values, t.shape().to_vec(), path.clone()))
    }

    fn tensor2(
        &self,
        key: &str,
        shape: [usize; 2],
        transpose: bool,
        dir: &Path,
        device: &Device,
    ) -> Result<Tensor<2>> {
        let (v, got, path) = self.get(key, dir)?;
        let stored = if transpose {
            [shape[1], shape[0]]
        } else {
            shape
        };
        if got != stored {
            return Err(ModelError::WeightShape {
                path,
                key: key.into(),
                expected: stored.to_vec(),
                got,
            });
        }
        // Transposed on the host, so the weight is a contiguous `[d_in,
        // d_out]` buffer like a freshly initialised one (not a strided view,
        // whose products round differently and pack slower).
        let v = if transpose {
            let [rows, cols] = stored;
            (0..rows * cols)
                .map(|k| v[(k % rows) * cols + k / rows])
                .collect()
        } else {
            v
        };
        Ok(Tensor::<2>::from_data(TensorData::new(v, shape), device))
    }

    fn tensor1(&self, key: &str, len: usize, dir: &Path, device: &Device) -> Result<Tensor<1>> {
        let (v, got, path) = self.get(key, dir)?;
        if got != [len] {
            return Err(ModelError::WeightShape {
                path,
                key: key.into(),
                expected: vec![len],
                got,
            });
        }
        Ok(Tensor::<1>::from_data(TensorData::new(v, [len]), device))
    }
}

fn set_linear(l: &mut Linear, w: Tensor<2>) {
    l.weight = Param::from_tensor(w);
}

/// Loads a Hugging Face Llama folder (`config.json` and its safetensors).
pub fn load_llama(dir: &Path, device: &Device) -> Result<(LlamaConfig, Llama)> {
    let config_path = dir.join("config.json");
    let cfg = LlamaConfig::from_hf_json(&config_path)?;
    // The model and its files are both in memory while it loads.
    crate::budget::check_fits(
        &config_path.display().to_string(),
        cfg.parameter_bytes().saturating_mul(2),
    )?;
    let ckpt = Checkpoint::open(dir)?;
    let mut model = cfg.init(device).map_err(|e| e.in_file(&config_path))?;
    let (d, ff, v) = (cfg.d_model, cfg.d_ff, cfg.vocab_size);
    let (q, kv) = (cfg.n_heads * cfg.head_dim, cfg.n_kv_heads * cfg.head_dim);
    model.embed_tokens.weight = Param::from_tensor(ckpt.tensor2(
        "model.embed_tokens.weight",
        [v, d],
        false,
        dir,
        device,
    )?);
    for (i, layer) in model.layers.iter_mut().enumerate() {
        let (a, m) = (&mut layer.self_attn, &mut layer.mlp);
        // HF key under `model.layers.{i}.`, the module, burn's `[in, out]`.
        let linears: [(&str, &mut Linear, [usize; 2]); 7] = [
            ("self_attn.q_proj", &mut a.q_proj, [d, q]),
            ("self_attn.k_proj", &mut a.k_proj, [d, kv]),
            ("self_attn.v_proj", &mut a.v_proj, [d, kv]),
            ("self_attn.o_proj", &mut a.o_proj, [q, d]),
            ("mlp.gate_proj", &mut m.gate_proj, [d, ff]),
            ("mlp.up_proj", &mut m.up_proj, [d, ff]),
            ("mlp.down_proj", &mut m.down_proj, [ff, d]),
        ];
        for (name, linear, shape) in linears {
            let key = format!("model.layers.{i}.{name}.weight");
            set_linear(linear, ckpt.tensor2(&key, shape, true, dir, device)?);
        }
        let norms = [
            ("input_layernorm", &mut layer.input_layernorm.gamma),
            (
                "post_attention_layernorm",
                &mut layer.post_attention_layernorm.gamma,
            ),
        ];
        for (name, gamma) in norms {
            let key = format!("model.layers.{i}.{name}.weight");
            *gamma = Param::from_tensor(ckpt.tensor1(&key, d, dir, device)?);
        }
    }
    model.norm.gamma = Param::from_tensor(ckpt.tensor1("model.norm.weight", d, dir, device)?);
    if let Some(head) = model.lm_head.as_mut() {
        set_linear(
            head,
            ckpt.tensor2("lm_head.weight", [d, v], true, dir, device)?,
        );
    }
    Ok((cfg, model))
}
