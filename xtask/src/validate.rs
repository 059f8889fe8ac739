//! `cargo xtask validate --data DIR`: reads a dataset folder (gen-data or
//! TravelUAV, detected from its layout) as training and `eval --data` would
//! (every episode's metadata, frames and images, and the samples and
//! tokens built from them), prints every problem with its file, field and
//! index to stderr, and a summary as JSON to stdout. Exits 1 if there is
//! any problem.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use forefly_data::{Dataset, DatasetLayout, SampleConfig, build_samples};
use forefly_metrics::{Split, path_length_m};
use forefly_model::InstructionTokenizer;
use serde_json::json;

#[derive(clap::Args, Debug)]
pub(crate) struct Args {
    /// Dataset folder: `gen-data` output (`manifest.json`, `episodes/`) or
    /// TravelUAV trajectory folders.
    #[arg(long)]
    data: PathBuf,
}

/// Minimum, median and maximum of `v` (`null`s when empty).
fn spread(mut v: Vec<f64>) -> serde_json::Value {
    v.sort_by(f64::total_cmp);
    match (v.first(), v.get(v.len() / 2), v.last()) {
        (Some(lo), Some(mid), Some(hi)) => json!({"min": lo, "median": mid, "max": hi}),
        _ => json!({"min": null, "median": null, "max": null}),
    }
}

/// Episode folders under `episodes/` that the manifest does not list (a
/// gen-data dataset whose manifest lost them: they would never be read).
fn unlisted(dataset: &Dataset) -> Result<Vec<PathBuf>> {
    let folder = dataset.root().join("episodes");
    let Ok(entries) = std::fs::read_dir(&folder) else {
        return Ok(Vec::new());
    };
    let mut out = Vec::new();
    for e in entries {
        let e = e.with_context(|| format!("listing {}", folder.display()))?;
        let name = e.file_name().to_string_lossy().into_owned();
        if !dataset.entries().iter().any(|d| d.id == name) {
            out.push(e.path());
        }
    }
    out.sort();
    Ok(out)
}

pub(crate) fn run(args: &Args) -> Result<()> {
    let dataset =
        Dataset::open(&args.data).with_context(|| format!("opening {}", args.data.display()))?;
    let tokenizer = InstructionTokenizer::builtin()?;
    let mut problems: Vec<String> = Vec::new();
    if dataset.layout() == DatasetLayout::Episodes {
        for p in unlisted(&dataset)? {
            problems.push(format!(
                "{}: an episode folder that manifest.json does not list (never read)",
                p.display()
            ));
        }
    }
    let (mut states, mut lengths, mut frames) = (Vec::new(), Vec::new(), 0usize);
    let mut splits = [0usize; 3];
    let mut sizes = std::collections::BTreeSet::new();
    for (i, entry) in dataset.entries().iter().enumerate() {
        let ep = match dataset.read(i) {
            Ok(ep) => ep,
            Err(e) => {
                problems.push(format!("episode {i} ({}): {e}", entry.id));
                continue;
            }
        };
        if let Err(e) = build_samples(&ep.meta.id, &ep.meta.poses, &SampleConfig::default()) {
            problems.push(format!("episode {i} ({}): samples: {e}", entry.id));
        }
        if let Err(e) = tokenizer.encode(&ep.meta.instruction) {
            problems.push(format!("episode {i} ({}): instruction: {e}", entry.id));
        }
        if ep.meta.instruction.trim().is_empty() {
            problems.push(format!(
                "{}: field `instruction`: empty",
                entry.dir.display()
            ));
        }
        let split = ep.split();
        splits[Split::ALL.iter().position(|s| *s == split).unwrap_or(0)] += 1;
        states.push(ep.meta.poses.len() as f64);
        lengths.push(path_length_m(&ep.positions()));
        frames += ep.meta.poses.len();
        sizes.insert((ep.meta.width, ep.meta.height));
    }
    for p in &problems {
        eprintln!("problem: {p}");
    }
    let read = states.len();
    let summary = json!({
        "data": args.data,
        "layout": dataset.layout().as_str(),
        "episodes": dataset.len(),
        "read": read,
        "frames": frames,
        "states_per_episode": spread(states),
        "route_length_m": spread(lengths),
        "view_sizes": sizes.iter().map(|(w, h)| format!("{w}x{h}")).collect::<Vec<_>>(),
        "splits": Split::ALL.iter().zip(splits)
            .map(|(s, n)| (s.as_str().to_owned(), json!(n)))
            .collect::<serde_json::Map<_, _>>(),
        "problems": problems.len(),
    });
    println!("{summary}");
    if !problems.is_empty() {
        bail!(
            "{}: {} problem(s) in {} episodes (listed above)",
            args.data.display(),
            problems.len(),
            dataset.len()
        );
    }
    eprintln!(
        "{}: {} episodes, {frames} frames, no problem",
        args.data.display(),
        dataset.len()
    );
    Ok(())
}
