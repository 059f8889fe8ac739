//! `cargo xtask gen-data`: expert demonstrations in the built-in world,
//! written as a dataset folder (`manifest.json`, `episodes/<id>/`), with the
//! five views of every step rendered along the expert route
//! ([`forefly_train::write_dataset`]).

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use forefly_metrics::Split;
use forefly_sim::Purpose;
use forefly_train::{DemonstrationSet, write_dataset};

use crate::cli::{Bars, parse_splits};

#[derive(clap::Args, Debug)]
pub(crate) struct Args {
    /// Episodes per split.
    #[arg(long, default_value_t = 100)]
    episodes: usize,
    /// Output dataset folder.
    #[arg(long)]
    out: PathBuf,
    /// Shifts the episode stream: seed S yields episodes S*1e5 .. S*1e5 + N.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Split: seen, unseen_map, unseen_object, or all.
    #[arg(long, default_value = "seen")]
    split: String,
    /// `train` (training demonstrations) or `eval` (evaluation episodes).
    #[arg(long, default_value = "train")]
    purpose: String,
    /// View resolution, pixels (the simulator's default camera is 48x48).
    #[arg(long, default_value_t = 48)]
    size: usize,
    /// Worker threads.
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Write into a non-empty --out: its `manifest.json` and `episodes/`
    /// are removed first (no stale episode stays beside the new manifest).
    #[arg(long)]
    force: bool,
}

/// Refuses a non-empty `out` unless `force`; with `force`, removes the
/// dataset a previous run left there.
fn prepare_out(out: &std::path::Path, force: bool) -> Result<()> {
    let entries = match std::fs::read_dir(out) {
        Ok(entries) => entries,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(e).with_context(|| format!("reading --out {}", out.display())),
    };
    // The lock this command holds does not make a folder a dataset.
    let held = entries
        .flatten()
        .filter(|e| e.file_name() != forefly_train::LOCK_FILE)
        .count();
    if held == 0 {
        return Ok(());
    }
    if !force {
        bail!(
            "--out {} is not empty: pass --force to replace the dataset there (its manifest.json and episodes/)",
            out.display()
        );
    }
    let episodes = out.join("episodes");
    if episodes.is_dir() {
        std::fs::remove_dir_all(&episodes)
            .with_context(|| format!("removing {}", episodes.display()))?;
    }
    let manifest = out.join("manifest.json");
    if manifest.is_file() {
        std::fs::remove_file(&manifest)
            .with_context(|| format!("removing {}", manifest.display()))?;
    }
    Ok(())
}

pub(crate) fn run(args: &Args) -> Result<()> {
    let splits = parse_splits(&args.split)?;
    let purpose = match args.purpose.as_str() {
        "train" => Purpose::Train,
        "eval" => Purpose::Eval,
        other => bail!("unknown purpose {other:?}: expected train or eval"),
    };
    if purpose == Purpose::Train && splits != [Split::Seen] {
        bail!(
            "training demonstrations come from the seen split only (use --purpose eval for the others)"
        );
    }
    // Seed S writes positions S*1e5 .. S*1e5 + N of each split's stream; a
    // stream ends at EPISODES_PER_STREAM, past which its positions would be
    // another stream's episodes (training data that is evaluation data).
    let limit = forefly_sim::EPISODES_PER_STREAM;
    let first = usize::try_from(args.seed)
        .ok()
        .and_then(|s| s.checked_mul(100_000));
    let Some(first) =
        first.filter(|f| f.checked_add(args.episodes).is_some_and(|end| end <= limit))
    else {
        bail!(
            "--seed {} with --episodes {} reaches past position {limit} of the episode stream (seed * 100000 + episodes must be at most {limit}): those episodes would be another stream's, e.g. seen evaluation episodes written as training demonstrations",
            args.seed,
            args.episodes
        );
    };
    // One writer per folder: a second gen-data (--force or not) on a folder
    // that a live one writes is refused, naming its process.
    let _lock = forefly_train::RunLock::acquire(&args.out)?;
    prepare_out(&args.out, args.force)?;
    let set = DemonstrationSet {
        splits,
        purpose,
        per_split: args.episodes,
        first,
        view_px: args.size,
        threads: args.threads,
    };
    let started = std::time::Instant::now();
    let ids = write_dataset(&args.out, &set, &Bars::default())?;
    eprintln!(
        "{} episodes in {:.1} s -> {}",
        ids.len(),
        started.elapsed().as_secs_f64(),
        args.out.display()
    );
    println!(
        "{}",
        serde_json::json!({"episodes": ids.len(), "out": args.out.display().to_string()})
    );
    Ok(())
}
