//! Training checkpoints that a run resumes from with the same losses as the
//! uninterrupted run.
//!
//! A checkpoint is a folder: the user-facing `config.json` +
//! `model.safetensors` (PyTorch-readable, see docs/weights.md), the same
//! weights as burnpack `train.bpk` (which keeps burn's parameter ids), the
//! AdamW state `optimizer.bpk` (keyed by those ids, which is why the
//! safetensors copy alone cannot restore it), and `progress.json` (where the
//! run stands). The folder is written under a scratch name and renamed into
//! place, and `latest` (a one-line file naming the newest folder) is replaced
//! atomically after it, so a crash at any instant leaves the previous
//! checkpoint intact. `checksums.json`, written last, holds every other
//! file's length and CRC-32: [`verify_checkpoint`] (run by
//! [`load_train_checkpoint`] and by a resumed run before it picks a folder)
//! refuses a truncated or corrupted file, naming it.

use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::optim::ModuleOptimizer;
use burn::store::{BurnpackStore, ModuleSnapshot};
use burn::tensor::Device;
use forefly_model::{ForeFly, ForeFlyConfig, save_checkpoint};

use crate::error::{Result, TrainError};
use crate::phase::Progress;

/// The pointer file naming the newest checkpoint folder.
pub const LATEST_FILE: &str = "latest";
const MODEL_PACK: &str = "train.bpk";
const OPTIM_PACK: &str = "optimizer.bpk";
const AVERAGE_PACK: &str = "average.bpk";
const PROGRESS_FILE: &str = "progress.json";
const CHECKSUMS_FILE: &str = "checksums.json";

/// A checkpoint read back.
pub struct Resumed {
    /// The model's config (with the head of its phase).
    pub config: ForeFlyConfig,
    /// The model, on the device given.
    pub model: ForeFly,
    /// The optimizer with its state.
    pub optim: ModuleOptimizer,
    /// The phase's weight average ([`crate::WeightAverage`]), when the run
    /// keeps one.
    pub average: Option<ForeFly>,
    /// Where the run stood.
    pub progress: Progress,
}

/// Writes a checkpoint of `model`, `optim` and the weight `average` (if the
/// run keeps one) as `root/<name>/` and points `root/latest` at it; returns
/// the folder. Older checkpoint folders in `root` but the previous one are
/// removed.
pub fn save_train_checkpoint(
    root: &Path,
    config: &ForeFlyConfig,
    model: &ForeFly,
    optim: &ModuleOptimizer,
    average: Option<&ForeFly>,
    progress: &Progress,
) -> Result<PathBuf> {
    let name = format!("{}-{:06}", progress.phase, progress.step);
    let dir = root.join(&name);
    let tmp = root.join(format!(".{name}.{}.tmp", std::process::id()));
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| TrainError::Io { path, source }
    };
    // Scratch folders left by a run killed while saving.
    if let Ok(entries) = std::fs::read_dir(root) {
        for e in entries.flatten() {
            let n = e.file_name().to_string_lossy().into_owned();
            if n.starts_with('.') && n.ends_with(".tmp") {
                let _ = std::fs::remove_dir_all(e.path());
            }
        }
    }
    // Not create_dir_all: a run folder removed mid-run is an error here,
    // not silently made again.
    std::fs::create_dir(&tmp).map_err(io(&tmp))?;
    let written = write_folder(&tmp, config, model, optim, average, progress).and_then(|()| {
        if dir.exists() {
            std::fs::remove_dir_all(&dir).map_err(io(&dir))?;
        }
        std::fs::rename(&tmp, &dir).map_err(io(&dir))
    });
    if let Err(e) = written {
        // A full disk, say: the scratch folder goes, the previous
        // checkpoint and `latest` were never touched.
        let _ = std::fs::remove_dir_all(&tmp);
        return Err(e);
    }
    let previous = latest_checkpoint(root)?;
    let pointer = root.join(LATEST_FILE);
    forefly_metrics::write_atomic(&pointer, name.as_bytes()).map_err(io(&pointer))?;
    // Keep the new folder and the one before it.
    let keep: Vec<PathBuf> = std::iter::once(dir.clone()).chain(previous).collect();
    for entry in std::fs::read_dir(root).map_err(io(root))?.flatten() {
        let p = entry.path();
        let hidden = entry.file_name().to_string_lossy().starts_with('.');
        if p.is_dir() && !hidden && !keep.contains(&p) && p.join(PROGRESS_FILE).is_file() {
            let _ = std::fs::remove_dir_all(&p);
        }
    }
    Ok(dir)
}

/// The files of one checkpoint into the scratch folder `tmp`, the
/// checksums last.
fn write_folder(
    tmp: &Path,
    config: &ForeFlyConfig,
    model: &ForeFly,
    optim: &ModuleOptimizer,
    average: Option<&ForeFly>,
    progress: &Progress,
) -> Result<()> {
    save_checkpoint(tmp, config, model)?;
    save_pack(model, &tmp.join(MODEL_PACK))?;
    if let Some(average) = average {
        save_pack(average, &tmp.join(AVERAGE_PACK))?;
    }
    let opack = tmp.join(OPTIM_PACK);
    optim
        .save(&opack)
        .map_err(|e| bad(&opack, format!("{e}")))?;
    let path = tmp.join(PROGRESS_FILE);
    let json = serde_json::to_string_pretty(progress).map_err(|e| bad(&path, e.to_string()))?;
    std::fs::write(&path, json).map_err(crate::error::io(&path))?;
    let mut sums = serde_json::Map::new();
    let mut names: Vec<String> = std::fs::read_dir(tmp)
        .map_err(crate::error::io(tmp))?
        .map(|e| e.map(|e| e.file_name().to_string_lossy().into_owned()))
        .collect::<std::io::Result<_>>()
        .map_err(crate::error::io(tmp))?;
    names.sort();
    for name in names {
        let file = tmp.join(&name);
        let bytes = std::fs::read(&file).map_err(crate::error::io(&file))?;
        sums.insert(
            name,
            serde_json::json!({"len": bytes.len(), "crc32": format!("{:08x}", crc32fast::hash(&bytes))}),
        );
    }
    let path = tmp.join(CHECKSUMS_FILE);
    let json = serde_json::to_string_pretty(&sums).map_err(|e| bad(&path, e.to_string()))?;
    std::fs::write(&path, json).map_err(crate::error::io(&path))
}

/// Checks every file `checksums.json` lists in the checkpoint folder `dir`:
/// there, of its length, of its CRC-32. A folder written before checksums
/// (no `checksums.json`) passes; its loaders still refuse a short file.
pub fn verify_checkpoint(dir: &Path) -> Result<()> {
    let path = dir.join(CHECKSUMS_FILE);
    if !path.exists() {
        return Ok(());
    }
    let text = forefly_metrics::read_regular_text(&path).map_err(crate::error::io(&path))?;
    let value = forefly_metrics::parse_json_strict(&text).map_err(|e| bad(&path, e.to_string()))?;
    let Some(sums) = value.as_object() else {
        return Err(bad(&path, "not an object of file checksums".into()));
    };
    for (name, sum) in sums {
        let file = dir.join(name);
        if name.contains(['/', '\\']) {
            return Err(bad(
                &path,
                format!("names {name:?}, not a file of the folder"),
            ));
        }
        let bytes = match std::fs::read(&file) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                return Err(bad(&file, "missing (checksums.json lists it)".into()));
            }
            Err(e) => return Err(crate::error::io(&file)(e)),
        };
        let len = sum["len"].as_u64();
        if len != Some(bytes.len() as u64) {
            return Err(bad(
                &file,
                format!(
                    "{} bytes, {} recorded (a truncated file)",
                    bytes.len(),
                    sum["len"]
                ),
            ));
        }
        let crc = format!("{:08x}", crc32fast::hash(&bytes));
        if sum["crc32"].as_str() != Some(crc.as_str()) {
            return Err(bad(
                &file,
                format!(
                    "checksum {crc}, {} recorded (a corrupted file)",
                    sum["crc32"]
                ),
            ));
        }
    }
    Ok(())
}

/// The checkpoint folders in `root` that hold a `progress.json`, newest
/// (by phase, then step) first.
pub fn checkpoint_folders(root: &Path) -> Result<Vec<(PathBuf, Progress)>> {
    let mut found = Vec::new();
    let entries = match std::fs::read_dir(root) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(found),
        Err(e) => return Err(crate::error::io(root)(e)),
    };
    for entry in entries.flatten() {
        let p = entry.path();
        let hidden = entry.file_name().to_string_lossy().starts_with('.');
        if hidden || !p.join(PROGRESS_FILE).is_file() {
            continue;
        }
        if let Ok(progress) = read_progress(&p) {
            found.push((p, progress));
        }
    }
    found.sort_by_key(|(_, p)| std::cmp::Reverse((p.phase, p.step)));
    Ok(found)
}

/// The folder `root/latest` names, if there is one.
pub fn latest_checkpoint(root: &Path) -> Result<Option<PathBuf>> {
    let pointer = root.join(LATEST_FILE);
    if !pointer.is_file() {
        return Ok(None);
    }
    let name = forefly_metrics::read_regular_text(&pointer).map_err(|source| TrainError::Io {
        path: pointer.clone(),
        source,
    })?;
    let name = name.trim();
    if name.is_empty() || name.contains(['/', '\\']) || name.starts_with('.') {
        return Err(bad(
            &pointer,
            format!("names {name:?}, not a checkpoint folder"),
        ));
    }
    let dir = root.join(name);
    if !dir.join(PROGRESS_FILE).is_file() {
        return Err(bad(
            &dir,
            "named by `latest` but has no progress.json".into(),
        ));
    }
    Ok(Some(dir))
}

/// Where the checkpoint folder `dir` stands (its `progress.json`).
pub fn read_progress(dir: &Path) -> Result<Progress> {
    let path = dir.join(PROGRESS_FILE);
    let text = forefly_metrics::read_regular_text(&path).map_err(|source| TrainError::Io {
        path: path.clone(),
        source,
    })?;
    let value = forefly_metrics::parse_json_strict(&text).map_err(|e| bad(&path, e.to_string()))?;
    serde_json::from_value(value).map_err(|e| bad(&path, e.to_string()))
}

/// Reads the checkpoint folder `dir`: the model is built from its
/// `config.json` on `device` and given the saved weights and parameter ids;
/// `optim` (a fresh optimizer of the phase) gets the saved state.
pub fn load_train_checkpoint(
    dir: &Path,
    optim: ModuleOptimizer,
    device: &Device,
) -> Result<Resumed> {
    verify_checkpoint(dir)?;
    let progress = read_progress(dir)?;
    let config_path = dir.join(forefly_model::CONFIG_FILE);
    let config: ForeFlyConfig = forefly_model::read_config(&config_path)?;
    // Training holds the weights, their gradients and two Adam moments.
    config.check_size(4).map_err(|e| e.in_file(&config_path))?;
    let init = || config.init(device).map_err(|e| e.in_file(&config_path));
    let mut model = load_pack(init()?, &dir.join(MODEL_PACK))?;
    model.visual = model.visual.frozen();
    let opack = dir.join(OPTIM_PACK);
    if !opack.is_file() {
        return Err(bad(&opack, "missing".into()));
    }
    let optim = optim
        .load(&opack)
        .map_err(|e| bad(&opack, format!("{e}")))?;
    let apack = dir.join(AVERAGE_PACK);
    let average = if apack.exists() {
        Some(load_pack(init()?, &apack)?.valid())
    } else {
        None
    };
    Ok(Resumed {
        config,
        model,
        optim,
        average,
        progress,
    })
}

/// `model`'s weights and parameter ids as the burnpack `pack`.
fn save_pack(model: &ForeFly, pack: &Path) -> Result<()> {
    let mut store = BurnpackStore::from_file(pack)
        .auto_extension(false)
        .overwrite(true);
    model
        .save_into(&mut store)
        .map_err(|e| bad(pack, format!("{e}")))
}

/// `model` with the weights and parameter ids of the burnpack `pack`, every
/// tensor present and none left over.
fn load_pack(mut model: ForeFly, pack: &Path) -> Result<ForeFly> {
    if !pack.is_file() {
        return Err(bad(pack, "missing, or not a regular file".into()));
    }
    let mut store = BurnpackStore::from_file(pack)
        .auto_extension(false)
        .allow_partial(false);
    let result = model
        .load_from(&mut store)
        .map_err(|e| bad(pack, format!("{e}")))?;
    if let Some(e) = result.errors.first() {
        return Err(bad(pack, format!("{e:?}")));
    }
    if let Some((key, _)) = result.missing.first() {
        return Err(bad(pack, format!("tensor `{key}` missing")));
    }
    if let Some(key) = result.unused.first() {
        return Err(bad(pack, format!("unexpected tensor `{key}`")));
    }
    Ok(model)
}

fn bad(path: &Path, reason: String) -> TrainError {
    TrainError::Checkpoint {
        path: path.to_path_buf(),
        reason,
    }
}
