//! The Markdown tables of a set of reference runs, from their
//! `results.json` files: the run itself, the navigation issue's acceptance
//! list, per split and seed beside the baselines, the held-out episodes,
//! and the README's one-sentence headline.

use std::fmt::Write as _;

use anyhow::{Context, Result};
use serde_json::Value;

/// One set of reference runs (a manifest entry) with its seeds' results.
pub(super) struct RunSet {
    pub(super) command: String,
    pub(super) commit: String,
    pub(super) machine: String,
    pub(super) date: String,
    /// `(seed, results.json)`, in seed order.
    pub(super) seeds: Vec<(u64, Value)>,
}

const SPLITS: [&str; 3] = ["seen", "unseen_map", "unseen_object"];

/// A number at `path` (keys) in `v`.
fn num(v: &Value, path: &[&str]) -> Result<f64> {
    let mut cur = v;
    for k in path {
        cur = cur
            .get(*k)
            .with_context(|| format!("results.json has no `{}`", path.join(".")))?;
    }
    cur.as_f64()
        .with_context(|| format!("results.json: `{}` is not a number", path.join(".")))
}

/// Every seed's value of `path`.
fn per_seed(runs: &RunSet, path: &[&str]) -> Result<Vec<f64>> {
    runs.seeds.iter().map(|(_, r)| num(r, path)).collect()
}

fn mean(xs: &[f64]) -> f64 {
    xs.iter().sum::<f64>() / xs.len().max(1) as f64
}

/// The sample standard deviation (0 for one value).
fn std(xs: &[f64]) -> f64 {
    if xs.len() < 2 {
        return 0.0;
    }
    let m = mean(xs);
    (xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (xs.len() - 1) as f64).sqrt()
}

fn slash(xs: &[f64], digits: usize) -> String {
    xs.iter()
        .map(|x| format!("{x:.digits$}"))
        .collect::<Vec<_>>()
        .join(" / ")
}

/// The seeds of `runs`, joined by `sep`.
fn seed_list(runs: &RunSet, sep: &str) -> String {
    runs.seeds
        .iter()
        .map(|(s, _)| s.to_string())
        .collect::<Vec<_>>()
        .join(sep)
}

pub(super) fn run_table(runs: &RunSet) -> String {
    let total: Vec<f64> = runs
        .seeds
        .iter()
        .filter_map(|(_, r)| num(r, &["run", "timings_s", "total"]).ok())
        .collect();
    let mut s = String::from("| | |\n|---|---|\n");
    let _ = writeln!(s, "| command | `{}` |", runs.command);
    let _ = writeln!(s, "| commit | `{}` |", runs.commit);
    let _ = writeln!(s, "| machine | {} |", runs.machine);
    let _ = writeln!(s, "| date | {} |", runs.date);
    let _ = writeln!(
        s,
        "| seeds | {} (end to end {} s) |",
        seed_list(runs, " / "),
        slash(&total, 0)
    );
    s
}

pub(super) fn acceptance_table(runs: &RunSet) -> Result<String> {
    let mut s = String::from("| Item | Bar | Measured |\n|---|---|---|\n");
    let total = per_seed(runs, &["run", "timings_s", "total"])?;
    let _ = writeln!(
        s,
        "| end to end, 2 cores | <= 900 s | {} s (seeds {}) |",
        slash(&total, 0),
        seed_list(runs, " / ")
    );
    let mut sr = Vec::new();
    let mut lowest = f64::INFINITY;
    let mut collided = Vec::new();
    let mut above_bearing = Vec::new();
    let mut ne_worst: f64 = 0.0;
    let mut random_ne = Vec::new();
    for split in SPLITS {
        let f = per_seed(runs, &["forefly", split, "full", "sr"])?;
        lowest = f.iter().copied().fold(lowest, f64::min);
        sr.push(mean(&f));
        collided.push(mean(&per_seed(
            runs,
            &["outcomes", "forefly", split, "full", "collided"],
        )?));
        above_bearing.push(mean(&f) - mean(&per_seed(runs, &["bearing", split, "full", "sr"])?));
        let ne = per_seed(runs, &["forefly", split, "full", "ne"])?;
        ne_worst = ne.iter().copied().fold(ne_worst, f64::max);
        random_ne.push(mean(&per_seed(runs, &["random", split, "full", "ne"])?));
    }
    let all_collided = mean(&per_seed(
        runs,
        &["outcomes", "forefly", "all", "full", "collided"],
    )?);
    let _ = writeln!(
        s,
        "| mean SR, seen / unseen_map / unseen_object | >= 40 / 30 / 30 % | **{} %** |",
        slash(&sr, 1)
    );
    let _ = writeln!(s, "| lowest seed on any split | >= 25 % | {lowest:.0} % |");
    let _ = writeln!(
        s,
        "| episodes that collide | <= 20 % | **{all_collided:.1} % of all** (by split {} %) |",
        slash(&collided, 1)
    );
    let _ = writeln!(
        s,
        "| NE below Random's, every split | < {} m | at most {ne_worst:.1} m |",
        slash(&random_ne, 1)
    );
    let _ = writeln!(
        s,
        "| mean SR above `bearing` (the aids alone), every split | > 0 points | by {} points |",
        slash(&above_bearing, 1)
    );
    Ok(s)
}

pub(super) fn splits_table(runs: &RunSet) -> Result<String> {
    let mut s = format!(
        "| Policy | Split | SR s{seeds} | SR mean ± std | NE mean ± std (m) | SPL mean | collided s{seeds} (%) | stopped far (%) | timed out (%) |\n|---|---|---|---:|---:|---:|---|---:|---:|\n",
        seeds = seed_list(runs, " / s")
    );
    for (policy, label) in [
        ("forefly", "ForeFly"),
        ("bearing", "bearing (aids alone)"),
        ("fixed", "Fixed"),
        ("random", "Random"),
    ] {
        for split in SPLITS {
            let sr = per_seed(runs, &[policy, split, "full", "sr"])?;
            let ne = per_seed(runs, &[policy, split, "full", "ne"])?;
            let spl = per_seed(runs, &[policy, split, "full", "spl"])?;
            let out = |k: &str| per_seed(runs, &["outcomes", policy, split, "full", k]);
            let _ = writeln!(
                s,
                "| {label} | {split} | {} | {:.1} ± {:.1} | {:.1} ± {:.1} | {:.1} | {} | {:.1} | {:.1} |",
                slash(&sr, 0),
                mean(&sr),
                std(&sr),
                mean(&ne),
                std(&ne),
                mean(&spl),
                slash(&out("collided")?, 0),
                mean(&out("stopped_far")?),
                mean(&out("timed_out")?),
            );
        }
    }
    Ok(s)
}

pub(super) fn holdout_table(runs: &RunSet) -> Result<String> {
    let n = per_seed(runs, &["holdout", "forefly", "seen", "full", "n"])?;
    let mut s = format!(
        "Held-out training-split episodes ({} per seed, never trained on: the numbers decisions use):\n\n| Policy | SR s{} | SR mean ± std | NE mean (m) | SPL mean |\n|---|---|---:|---:|---:|\n",
        slash(&n, 0),
        seed_list(runs, " / s")
    );
    for (policy, label) in [
        ("forefly", "ForeFly (the run's model)"),
        ("forefly_last", "ForeFly, last step's weights"),
        ("bearing", "bearing (aids alone)"),
    ] {
        let sr = per_seed(runs, &["holdout", policy, "seen", "full", "sr"])?;
        let ne = per_seed(runs, &["holdout", policy, "seen", "full", "ne"])?;
        let spl = per_seed(runs, &["holdout", policy, "seen", "full", "spl"])?;
        let _ = writeln!(
            s,
            "| {label} | {} | {:.1} ± {:.1} | {:.1} | {:.1} |",
            slash(&sr, 1),
            mean(&sr),
            std(&sr),
            mean(&ne),
            mean(&spl)
        );
    }
    Ok(s)
}

pub(super) fn headline(runs: &RunSet) -> Result<String> {
    let mut sr = Vec::new();
    let mut bearing = Vec::new();
    for split in SPLITS {
        sr.push(mean(&per_seed(runs, &["forefly", split, "full", "sr"])?));
        bearing.push(mean(&per_seed(runs, &["bearing", split, "full", "sr"])?));
    }
    let collided = mean(&per_seed(
        runs,
        &["outcomes", "forefly", "all", "full", "collided"],
    )?);
    Ok(format!(
        "At today's default the tiny agent reaches a mean SR of {} % (seen / unseen_map / \
         unseen_object, seeds {}, `{}`), {collided:.1} % of its episodes colliding, against {} % \
         for the navigation aids alone; but it lands on TravelUAV's ideal landing notice and does \
         not yet use its instruction's words ([docs/results.md](docs/results.md)).\n",
        slash(&sr, 1),
        seed_list(runs, ", "),
        runs.commit,
        slash(&bearing, 0),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::test_set;

    #[test]
    fn mean_and_sample_std() {
        assert_eq!(mean(&[78.0, 82.0, 85.0]), 81.66666666666667);
        assert_eq!(format!("{:.1}", std(&[78.0, 82.0, 85.0])), "3.5");
        assert_eq!(std(&[5.0]), 0.0);
        let s = test_set(&[50.0, 70.0]);
        assert_eq!(
            per_seed(&s, &["forefly", "seen", "full", "sr"]).expect("sr"),
            vec![50.0, 70.0]
        );
        assert!(per_seed(&s, &["bearing", "seen", "full", "sr"]).is_err());
    }
}
