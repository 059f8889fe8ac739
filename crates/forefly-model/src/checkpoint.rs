//! Whole-model weights as safetensors, readable by PyTorch
//! (`safetensors.torch.load_file`): keys are the module paths
//! (`llm.model.layers.0.self_attn.q_proj.weight`, see docs/weights.md),
//! linear weights stored `[out, in]` as `torch.nn.Linear` keeps them, norms
//! as `weight`/`bias`. Written by burn-store, which saves to a scratch file and
//! renames it into place, so a crash never leaves a half-written checkpoint.
//!
//! Loading is strict: every tensor of the module must be in the file with its
//! shape and dtype, and the file must hold nothing else; any difference is a
//! typed error naming the key.

use std::path::Path;

use burn::store::{
    ApplyError, BurnToPyTorchAdapter, ModuleSnapshot, PyTorchToBurnAdapter, SafetensorsStore,
    SafetensorsStoreError,
};
use burn::tensor::Device;

use crate::error::{ModelError, Result};
use crate::forefly::{ForeFly, ForeFlyConfig};

/// File names inside a checkpoint folder.
pub const WEIGHTS_FILE: &str = "model.safetensors";
/// The [`ForeFlyConfig`] as JSON.
pub const CONFIG_FILE: &str = "config.json";

/// Writes every parameter of `module` to `path` (replacing it atomically).
pub fn save_weights<M: ModuleSnapshot>(module: &M, path: &Path) -> Result<()> {
    let mut store = SafetensorsStore::from_file(path)
        .with_to_adapter(BurnToPyTorchAdapter)
        .metadata("format", "pt")
        .overwrite(true);
    module
        .save_into(&mut store)
        .map_err(|e| store_error(e, path))
}

/// Loads `path` into `module`, returning it; on any mismatch the partly
/// loaded module is dropped and the error names the first offending key.
pub fn load_weights<M: ModuleSnapshot>(mut module: M, path: &Path) -> Result<M> {
    check_header(&module, path)?;
    let mut store = SafetensorsStore::from_file(path)
        .with_from_adapter(PyTorchToBurnAdapter)
        .allow_partial(true)
        .validate(false);
    let result = module
        .load_from(&mut store)
        .map_err(|e| store_error(e, path))?;
    if let Some(e) = result.errors.first() {
        return Err(apply_error(e, path));
    }
    if let Some((key, _)) = result.missing.first() {
        return Err(ModelError::MissingWeight {
            key: key.clone(),
            path: path.to_path_buf(),
        });
    }
    if let Some(key) = result.unused.first() {
        return Err(ModelError::UnexpectedWeight {
            key: key.clone(),
            path: path.to_path_buf(),
        });
    }
    Ok(module)
}

/// Checks `path` against `module` before burn-store reads it: from the
/// header (bounded by the file's size, so a hostile length allocates
/// nothing) every tensor present, F32 (burn-store would cast F64 or F16
/// silently), with the module's shape in the file's PyTorch layout and
/// offsets that hold it, nothing else in the file; then, streaming the
/// data, every value finite.
fn check_header<M: ModuleSnapshot>(module: &M, path: &Path) -> Result<()> {
    use std::io::Read;
    let bad = |message: String| ModelError::Safetensors {
        path: path.to_path_buf(),
        message,
    };
    let io = |source| ModelError::Io {
        path: path.to_path_buf(),
        source,
    };
    let (mut file, size) = forefly_metrics::open_regular(path).map_err(io)?;
    let mut len = [0u8; 8];
    file.read_exact(&mut len)
        .map_err(|_| bad(format!("{size} bytes: too short for a header")))?;
    let n = u64::from_le_bytes(len);
    if n > size.saturating_sub(8) {
        return Err(bad(format!(
            "header length {n} exceeds the file's {size} bytes"
        )));
    }
    let mut header = vec![0u8; n as usize];
    file.read_exact(&mut header).map_err(io)?;
    let mut json: serde_json::Map<String, serde_json::Value> =
        serde_json::from_slice(&header).map_err(|e| bad(format!("header: {e}")))?;
    json.remove("__metadata__");
    let expected = module.collect(None, Some(Box::new(BurnToPyTorchAdapter)), false);
    let mut spans: Vec<(u64, u64, String)> = Vec::with_capacity(expected.len());
    for t in &expected {
        let info = json
            .remove(&t.name)
            .ok_or_else(|| ModelError::MissingWeight {
                key: t.name.clone(),
                path: path.to_path_buf(),
            })?;
        let dtype = info
            .get("dtype")
            .and_then(|d| d.as_str())
            .unwrap_or("<none>");
        if dtype != "F32" {
            return Err(ModelError::WeightDtype {
                path: path.to_path_buf(),
                key: t.name.clone(),
                dtype: dtype.into(),
                expected: "F32".into(),
            });
        }
        let got: Vec<usize> = info
            .get("shape")
            .and_then(|s| s.as_array())
            .map(|a| {
                a.iter()
                    .filter_map(|v| v.as_u64())
                    .map(|v| v as usize)
                    .collect()
            })
            .unwrap_or_default();
        if got != t.shape.to_vec() {
            return Err(ModelError::WeightShape {
                path: path.to_path_buf(),
                key: t.name.clone(),
                expected: t.shape.to_vec(),
                got,
            });
        }
        let offsets: Vec<u64> = info
            .get("data_offsets")
            .and_then(|s| s.as_array())
            .map(|a| a.iter().filter_map(serde_json::Value::as_u64).collect())
            .unwrap_or_default();
        let want = 4 * got.iter().product::<usize>() as u64;
        match offsets[..] {
            [start, end] if end >= start && end - start == want => {
                spans.push((start, end, t.name.clone()));
            }
            _ => {
                return Err(bad(format!(
                    "`{}`: data_offsets {offsets:?} do not hold {want} bytes",
                    t.name
                )));
            }
        }
    }
    if let Some(key) = json.keys().next() {
        return Err(ModelError::UnexpectedWeight {
            key: key.clone(),
            path: path.to_path_buf(),
        });
    }
    check_finite(file, size - 8 - n, spans, path)
}

/// Streams the data section of `file` (positioned at its start, `len`
/// bytes long) and refuses the first NaN or infinity, naming its tensor:
/// a checkpoint that would make every output NaN is an error at load.
fn check_finite(
    file: std::fs::File,
    len: u64,
    mut spans: Vec<(u64, u64, String)>,
    path: &Path,
) -> Result<()> {
    use std::io::Read;
    spans.sort();
    let mut reader = std::io::BufReader::with_capacity(1 << 16, file);
    let mut at = 0u64;
    let mut buf = vec![0u8; 1 << 16];
    for (start, end, key) in spans {
        if start < at || end > len {
            return Err(ModelError::Safetensors {
                path: path.to_path_buf(),
                message: format!("`{key}`: data_offsets [{start}, {end}] overlap or pass the end"),
            });
        }
        std::io::copy(&mut (&mut reader).take(start - at), &mut std::io::sink()).map_err(
            |source| ModelError::Io {
                path: path.to_path_buf(),
                source,
            },
        )?;
        let mut index = 0usize;
        let mut left = end - start;
        while left > 0 {
            let chunk = left.min(buf.len() as u64) as usize;
            reader
                .read_exact(&mut buf[..chunk])
                .map_err(|source| ModelError::Io {
                    path: path.to_path_buf(),
                    source,
                })?;
            for b in buf[..chunk].chunks_exact(4) {
                let value = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
                if !value.is_finite() {
                    return Err(ModelError::NonFiniteWeight {
                        path: path.to_path_buf(),
                        key,
                        index,
                        value,
                    });
                }
                index += 1;
            }
            left -= chunk as u64;
        }
        at = end;
    }
    Ok(())
}

/// Writes a checkpoint folder: [`CONFIG_FILE`] and [`WEIGHTS_FILE`].
pub fn save_checkpoint(dir: &Path, config: &ForeFlyConfig, model: &ForeFly) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|source| ModelError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    save_weights(model, &dir.join(WEIGHTS_FILE))?;
    let json = serde_json::to_string_pretty(config).map_err(|e| ModelError::Json {
        path: dir.join(CONFIG_FILE),
        message: e.to_string(),
    })?;
    write_atomic(&dir.join(CONFIG_FILE), json.as_bytes())
}

/// Reads a checkpoint folder written by [`save_checkpoint`].
pub fn load_checkpoint(dir: &Path, device: &Device) -> Result<(ForeFlyConfig, ForeFly)> {
    let path = dir.join(CONFIG_FILE);
    let config = read_config(&path)?;
    let model = config.init(device).map_err(|e| e.in_file(&path))?;
    let model = load_weights(model, &dir.join(WEIGHTS_FILE))?;
    Ok((config, model))
}

/// Reads a [`ForeFlyConfig`] as [`save_checkpoint`] writes it, strictly: a
/// repeated or unknown key (a misspelt field would silently take its
/// default) is an error naming it, and every dimension is checked against
/// its bound and this machine's memory (docs/limits.md).
pub fn read_config(path: &Path) -> Result<ForeFlyConfig> {
    let json = |message: String| ModelError::Json {
        path: path.to_path_buf(),
        message,
    };
    let text = forefly_metrics::read_regular_text(path).map_err(|source| ModelError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let value = forefly_metrics::parse_json_strict(&text).map_err(|e| json(e.to_string()))?;
    let reference = serde_json::to_value(ForeFlyConfig::tiny()).map_err(|e| json(e.to_string()))?;
    if let Some(key) = forefly_metrics::unknown_key(&value, &reference) {
        return Err(ModelError::ConfigField {
            path: path.to_path_buf(),
            field: key,
            reason: "unknown field (misspelt?); the fields are those of ForeFlyConfig".into(),
        });
    }
    let config: ForeFlyConfig = serde_json::from_value(value).map_err(|e| json(e.to_string()))?;
    config.check_size(1).map_err(|e| e.in_file(path))?;
    Ok(config)
}

/// [`forefly_metrics::write_atomic`], its error naming `path`.
fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    forefly_metrics::write_atomic(path, bytes).map_err(|source| ModelError::Io {
        path: path.to_path_buf(),
        source,
    })
}

fn store_error(e: SafetensorsStoreError, path: &Path) -> ModelError {
    match e {
        SafetensorsStoreError::Io(source) => ModelError::Io {
            path: path.to_path_buf(),
            source,
        },
        other => ModelError::Safetensors {
            path: path.to_path_buf(),
            message: other.to_string(),
        },
    }
}

fn apply_error(e: &ApplyError, path: &Path) -> ModelError {
    let path = path.to_path_buf();
    match e {
        ApplyError::ShapeMismatch {
            path: key,
            expected,
            found,
        } => ModelError::WeightShape {
            path,
            key: key.clone(),
            expected: expected.to_vec(),
            got: found.to_vec(),
        },
        ApplyError::DTypeMismatch {
            path: key,
            expected,
            found,
        } => ModelError::WeightDtype {
            path,
            key: key.clone(),
            dtype: format!("{found:?}"),
            expected: format!("{expected:?}"),
        },
        ApplyError::AdapterError { path: key, message }
        | ApplyError::LoadError { path: key, message } => ModelError::Safetensors {
            path,
            message: format!("`{key}`: {message}"),
        },
    }
}
