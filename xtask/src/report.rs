//! `cargo xtask report`: rewrites every generated table in `docs/` (and the
//! headline sentence of `README.md`) from the
//! reference runs kept under `docs/runs/` (`manifest.json` names each set of
//! runs: its command, commit, machine, date and one `results.json` per
//! seed), so no figure of those tables is copied by hand.
//!
//! A generated table sits between the lines `<!-- report:NAME -->` and
//! `<!-- /report:NAME -->` in any Markdown file under `docs/`; `NAME` is
//! `SET-KIND` with `SET` a key of the manifest and `KIND` one of
//! [`KINDS`]. Everything outside the markers is left as it is.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use serde_json::Value;

/// The tables a set of runs gives.
const KINDS: [&str; 5] = ["run", "acceptance", "splits", "holdout", "headline"];

mod tables;

use tables::{RunSet, acceptance_table, headline, holdout_table, run_table, splits_table};

#[derive(clap::Args, Debug)]
pub(crate) struct Args {
    /// The repository root whose `docs/` is rewritten (default: this
    /// workspace).
    #[arg(long, hide = true)]
    root: Option<PathBuf>,
    /// Change nothing; exit with an error naming every file whose tables
    /// are not what the runs give.
    #[arg(long)]
    check: bool,
}

pub(crate) fn run(args: &Args) -> Result<()> {
    let root = match &args.root {
        Some(r) => r.clone(),
        None => Path::new(env!("CARGO_MANIFEST_DIR"))
            .parent()
            .context("the workspace root")?
            .to_path_buf(),
    };
    let docs = root.join("docs");
    let sets = read_manifest(&docs.join("runs"))?;
    let mut stale = Vec::new();
    let mut files = markdown_files(&docs)?;
    let readme = root.join("README.md");
    if readme.is_file() {
        files.push(readme);
    }
    for file in files {
        let text = std::fs::read_to_string(&file)
            .with_context(|| format!("reading {}", file.display()))?;
        let new = regenerate(&text, &sets).with_context(|| file.display().to_string())?;
        if new != text {
            stale.push(file.clone());
            if !args.check {
                std::fs::write(&file, &new)
                    .with_context(|| format!("writing {}", file.display()))?;
            }
        }
    }
    for f in &stale {
        eprintln!(
            "{} {}",
            if args.check { "stale:" } else { "rewrote" },
            f.display()
        );
    }
    if args.check && !stale.is_empty() {
        bail!("{} file(s) differ from `cargo xtask report`", stale.len());
    }
    Ok(())
}

fn field<'a>(obj: &'a Value, key: &str, at: &str) -> Result<&'a str> {
    obj.get(key)
        .and_then(Value::as_str)
        .with_context(|| format!("{at}: field `{key}` (a string) is missing"))
}

/// `(seed, JSON)` of each `"seed": "file"` of `files`, the files read from
/// `dir`; `at` names the manifest entry in errors.
fn seed_files(
    dir: &Path,
    at: &str,
    files: &serde_json::Map<String, Value>,
) -> Result<Vec<(u64, Value)>> {
    let mut out = Vec::with_capacity(files.len());
    for (seed, file) in files {
        let seed: u64 = seed
            .parse()
            .with_context(|| format!("{at}: seed {seed:?} is not a number"))?;
        let file = file
            .as_str()
            .with_context(|| format!("{at}: seed {seed}: expected a file name"))?;
        let p = dir.join(file);
        let text = std::fs::read(&p).with_context(|| format!("reading {}", p.display()))?;
        let v: Value =
            serde_json::from_slice(&text).with_context(|| format!("{}: JSON", p.display()))?;
        out.push((seed, v));
    }
    Ok(out)
}

fn read_manifest(dir: &Path) -> Result<BTreeMap<String, RunSet>> {
    let path = dir.join("manifest.json");
    let bytes = std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?;
    let manifest: Value =
        serde_json::from_slice(&bytes).with_context(|| format!("{}: JSON", path.display()))?;
    let Some(entries) = manifest.as_object() else {
        bail!("{}: expected an object of run sets", path.display());
    };
    let mut out = BTreeMap::new();
    for (name, entry) in entries {
        let at = format!("{} `{name}`", path.display());
        let known = [
            "command", "commit", "machine", "date", "seeds", "ideal", "further",
        ];
        if let Some(k) = entry
            .as_object()
            .and_then(|o| o.keys().find(|k| !known.contains(&k.as_str())))
        {
            bail!("{at}: unknown field `{k}` (expected {known:?})");
        }
        let Some(files) = entry.get("seeds").and_then(Value::as_object) else {
            bail!("{at}: field `seeds` (seed -> results file) is missing");
        };
        let mut seeds = seed_files(dir, &at, files)?;
        seeds.sort_by_key(|(s, _)| *s);
        if seeds.is_empty() {
            bail!("{at}: no seed");
        }
        let further = match entry.get("further") {
            None => Vec::new(),
            Some(files) => {
                let Some(files) = files.as_object() else {
                    bail!("{at}: field `further` must map seeds to `eval --json` files");
                };
                seed_files(dir, &format!("{at}: further"), files)?
            }
        };
        let ideal = match entry.get("ideal") {
            None => None,
            Some(v) => Some(
                v.as_str()
                    .with_context(|| format!("{at}: field `ideal` must name a run set"))?
                    .to_owned(),
            ),
        };
        out.insert(
            name.clone(),
            RunSet {
                command: field(entry, "command", &at)?.to_owned(),
                commit: field(entry, "commit", &at)?.to_owned(),
                machine: field(entry, "machine", &at)?.to_owned(),
                date: field(entry, "date", &at)?.to_owned(),
                seeds,
                ideal,
                further,
            },
        );
    }
    for (name, set) in &out {
        if let Some(ideal) = &set.ideal
            && !out.contains_key(ideal)
        {
            bail!(
                "{} `{name}`: field `ideal` names `{ideal}`, which is not a run set here",
                path.display()
            );
        }
    }
    Ok(out)
}

fn markdown_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).with_context(|| format!("reading {}", d.display()))? {
            let p = e?.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "md") {
                out.push(p);
            }
        }
    }
    out.sort();
    Ok(out)
}

/// `text` with every generated block rewritten.
fn regenerate(text: &str, sets: &BTreeMap<String, RunSet>) -> Result<String> {
    let mut out = String::with_capacity(text.len());
    let mut open: Option<(String, usize)> = None;
    for (i, line) in text.split_inclusive('\n').enumerate() {
        let marker = line.trim_end();
        match &open {
            None => {
                out.push_str(line);
                if let Some(name) = marker
                    .strip_prefix("<!-- report:")
                    .and_then(|m| m.strip_suffix("-->"))
                {
                    open = Some((name.trim().to_owned(), i + 1));
                    if !line.ends_with('\n') {
                        out.push('\n');
                    }
                    out.push_str(&table(name.trim(), sets)?);
                }
            }
            Some((name, _)) => {
                if marker == format!("<!-- /report:{name} -->") {
                    out.push_str(line);
                    open = None;
                }
            }
        }
    }
    if let Some((name, line)) = open {
        bail!("line {line}: `<!-- report:{name} -->` has no `<!-- /report:{name} -->`");
    }
    Ok(out)
}

fn table(name: &str, sets: &BTreeMap<String, RunSet>) -> Result<String> {
    let Some((set, kind)) = KINDS
        .iter()
        .find_map(|k| name.strip_suffix(&format!("-{k}")).map(|s| (s, *k)))
    else {
        bail!("report block `{name}`: expected SET-KIND, KIND one of {KINDS:?}");
    };
    let Some(runs) = sets.get(set) else {
        bail!("report block `{name}`: no run set `{set}` in docs/runs/manifest.json");
    };
    Ok(match kind {
        "run" => run_table(runs),
        "acceptance" => acceptance_table(runs, sets)?,
        "splits" => splits_table(runs)?,
        "headline" => headline(runs)?,
        _ => holdout_table(runs)?,
    })
}

/// A run set of one `forefly` seen result per value (SR = value), for tests.
#[cfg(test)]
fn test_set(values: &[f64]) -> RunSet {
    let result = |v: f64| {
        let m = serde_json::json!({"full": {"n": 2, "sr": v, "ne": 10.0, "spl": v / 2.0}});
        serde_json::json!({"forefly": {"seen": m}, "run": {"timings_s": {"total": 400.0}}})
    };
    RunSet {
        command: "cargo xtask train".into(),
        commit: "abc1234".into(),
        machine: "test".into(),
        date: "2026-12-20".into(),
        ideal: None,
        further: Vec::new(),
        seeds: values
            .iter()
            .enumerate()
            .map(|(k, &v)| (k as u64, result(v)))
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blocks_are_rewritten_and_the_rest_kept() {
        let sets = BTreeMap::from([("d".to_owned(), test_set(&[50.0, 70.0]))]);
        let text = "intro\n<!-- report:d-run -->\nold\n<!-- /report:d-run -->\noutro\n";
        let new = regenerate(text, &sets).expect("regenerated");
        assert!(new.starts_with("intro\n<!-- report:d-run -->\n| | |\n"));
        assert!(new.contains(
            "| seeds | 0 / 1 (end to end 400 / 400 s) |\n<!-- /report:d-run -->\noutro\n"
        ));
        assert!(!new.contains("old"));
        // Regenerating is a fixed point.
        assert_eq!(regenerate(&new, &sets).expect("again"), new);
        assert!(regenerate("<!-- report:x-run -->\n<!-- /report:x-run -->\n", &sets).is_err());
        assert!(regenerate("<!-- report:d-nope -->\n<!-- /report:d-nope -->\n", &sets).is_err());
        assert!(regenerate("<!-- report:d-run -->\nno end\n", &sets).is_err());
        // A marker inside a line of prose is prose.
        let prose = "between `<!-- report:... -->` markers\n";
        assert_eq!(regenerate(prose, &sets).expect("prose"), prose);
    }
}
