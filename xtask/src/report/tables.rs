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
    /// The set of the same pipeline at `--landing-notice ideal`, if kept.
    pub(super) ideal: Option<String>,
    /// `(seed, eval --json)` of further evaluation episodes, if kept.
    pub(super) further: Vec<(u64, Value)>,
}

/// The issue-17 bars: mean SR per split, lowest seed per split (percent).
const MEAN_SR_BAR: [f64; 3] = [60.0, 50.0, 30.0];
const LOWEST_SR_BAR: [f64; 3] = [45.0, 35.0, 20.0];

fn holds(ok: bool) -> &'static str {
    if ok { "yes" } else { "**no**" }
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

/// The mean over seeds of `policy`'s SR on each split, in [`SPLITS`] order.
fn split_sr_means(runs: &RunSet, policy: &str) -> Result<Vec<f64>> {
    SPLITS
        .iter()
        .map(|split| Ok(mean(&per_seed(runs, &[policy, split, "full", "sr"])?)))
        .collect()
}

/// Whether any seed of the set flew its network behind the depth reflex
/// (`run.reflex` of a run's results.json, `eval.reflex` of `eval --json`;
/// runs from before the reflex have none), a hand-written rule that issue
/// 17 keeps out of the model's policy path (history 45).
fn reflex_guarded(runs: &RunSet) -> bool {
    runs.seeds.iter().any(|(_, r)| {
        ["/run/reflex", "/eval/reflex"].iter().any(|at| {
            r.pointer(at)
                .and_then(Value::as_str)
                .is_some_and(|x| x != "none")
        })
    })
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

/// Issue 17's acceptance list for a set at `--landing-notice none`, with
/// its `ideal` companion set and further episodes where the manifest keeps
/// them (rows without them say so).
pub(super) fn acceptance_table(
    runs: &RunSet,
    sets: &std::collections::BTreeMap<String, RunSet>,
) -> Result<String> {
    let mut s = String::from("| Item | Bar | Measured | Holds |\n|---|---|---|---|\n");
    let total = per_seed(runs, &["run", "timings_s", "total"])?;
    let _ = writeln!(
        s,
        "| end to end, 2 cores | <= 900 s per seed | {} s (seeds {}) | {} |",
        slash(&total, 0),
        seed_list(runs, " / "),
        holds(total.iter().all(|&t| t <= 900.0))
    );
    let (mut sr, mut lowest, mut collided) = (Vec::new(), Vec::new(), Vec::new());
    let shuffled = split_sr_means(runs, "forefly_shuffled")?;
    let blank = split_sr_means(runs, "forefly_blank")?;
    let avoid = split_sr_means(runs, "bearing_avoid")?;
    for split in SPLITS {
        let f = per_seed(runs, &["forefly", split, "full", "sr"])?;
        lowest.push(f.iter().copied().fold(f64::INFINITY, f64::min));
        sr.push(mean(&f));
        collided.push(mean(&per_seed(
            runs,
            &["outcomes", "forefly", split, "full", "collided"],
        )?));
    }
    let all_collided = mean(&per_seed(
        runs,
        &["outcomes", "forefly", "all", "full", "collided"],
    )?);
    let _ = writeln!(
        s,
        "| mean SR, seen / unseen_map / unseen_object | >= {} % | **{} %** | {} |",
        slash(&MEAN_SR_BAR, 0),
        slash(&sr, 1),
        holds(sr.iter().zip(MEAN_SR_BAR).all(|(v, b)| *v >= b))
    );
    let _ = writeln!(
        s,
        "| lowest seed, per split | >= {} % | {} % | {} |",
        slash(&LOWEST_SR_BAR, 0),
        slash(&lowest, 0),
        holds(lowest.iter().zip(LOWEST_SR_BAR).all(|(v, b)| *v >= b))
    );
    let _ = writeln!(
        s,
        "| episodes that collide | <= 10 % of all, no split above 15 % | {all_collided:.1} % of all (by split {} %) | {} |",
        slash(&collided, 1),
        holds(all_collided <= 10.0 && collided.iter().all(|&c| c <= 15.0))
    );
    let guarded = reflex_guarded(runs);
    let _ = writeln!(
        s,
        "| no hand-written rule in the policy path | the network's actions as they are | {} | {} |",
        if guarded {
            "every action guarded by the depth reflex (`--reflex depth`)"
        } else {
            "no reflex (`--reflex none`)"
        },
        holds(!guarded)
    );
    let half: Vec<f64> = sr.iter().map(|v| v / 2.0).collect();
    let _ = writeln!(
        s,
        "| reading: SR with shuffled instructions | <= half the true SR ({} %) | {} % | {} |",
        slash(&half, 1),
        slash(&shuffled, 1),
        holds(shuffled.iter().zip(&half).all(|(v, b)| v <= b))
    );
    let third: Vec<f64> = sr.iter().map(|v| v / 3.0).collect();
    let _ = writeln!(
        s,
        "| seeing: SR with blank views | <= a third of the true SR ({} %) | {} % | {} |",
        slash(&third, 1),
        slash(&blank, 1),
        holds(blank.iter().zip(&third).all(|(v, b)| v <= b))
    );
    match runs.ideal.as_ref().and_then(|n| sets.get(n)) {
        Some(ideal) => {
            let isr = split_sr_means(ideal, "forefly")?;
            let _ = writeln!(
                s,
                "| `--landing-notice ideal`: mean SR (seeds {}) | >= 80 % every split | {} % | {} |",
                seed_list(ideal, ", "),
                slash(&isr, 1),
                holds(isr.iter().all(|&v| v >= 80.0))
            );
            let _ = writeln!(
                s,
                "| `--landing-notice ideal` above `bearing-avoid` | every split | {} % against {} % | {} |",
                slash(&isr, 1),
                slash(&avoid, 1),
                holds(isr.iter().zip(&avoid).all(|(a, b)| a > b))
            );
        }
        None => {
            let _ = writeln!(
                s,
                "| `--landing-notice ideal`: mean SR, and above `bearing-avoid` | >= 80 %, every split | not kept in docs/runs | **no** |"
            );
        }
    }
    for (seed, further) in &runs.further {
        let Some((_, own)) = runs.seeds.iter().find(|(k, _)| k == seed) else {
            continue;
        };
        let (mut a, mut b) = (Vec::new(), Vec::new());
        for split in SPLITS {
            a.push(num(own, &["forefly", split, "full", "sr"])?);
            b.push(num(further, &["forefly", split, "full", "sr"])?);
        }
        let n = num(further, &["forefly", "seen", "full", "n"])?;
        let _ = writeln!(
            s,
            "| seed {seed} on {n:.0} further evaluation episodes per split | within 5 points of its run's SR ({} %) | {} % | {} |",
            slash(&a, 0),
            slash(&b, 1),
            holds(a.iter().zip(&b).all(|(x, y)| (x - y).abs() <= 5.0))
        );
    }
    Ok(s)
}

pub(super) fn splits_table(runs: &RunSet) -> Result<String> {
    let mut s = format!(
        "| Policy | Split | SR s{seeds} | SR mean ± std | NE mean ± std (m) | SPL mean | collided s{seeds} (%) | stopped far (%) | timed out (%) |\n|---|---|---|---:|---:|---:|---|---:|---:|\n",
        seeds = seed_list(runs, " / s")
    );
    let guard = if reflex_guarded(runs) {
        " + depth reflex"
    } else {
        ""
    };
    for (policy, label) in [
        ("forefly", "ForeFly"),
        ("forefly_shuffled", "ForeFly, shuffled instructions"),
        ("forefly_blank", "ForeFly, blank views"),
        ("bearing_avoid", "bearing-avoid (ideal notice)"),
        ("bearing", "bearing (aids alone, ideal notice)"),
        ("fixed", "Fixed"),
        ("random", "Random"),
    ] {
        if runs.seeds.iter().all(|(_, r)| r.get(policy).is_none()) {
            continue;
        }
        for split in SPLITS {
            let sr = per_seed(runs, &[policy, split, "full", "sr"])?;
            let ne = per_seed(runs, &[policy, split, "full", "ne"])?;
            let spl = per_seed(runs, &[policy, split, "full", "spl"])?;
            let out = |k: &str| per_seed(runs, &["outcomes", policy, split, "full", k]);
            // Blank views give the reflex no depth: it is off there.
            let label = if policy.starts_with("forefly") && policy != "forefly_blank" {
                format!("{label}{guard}")
            } else {
                label.to_owned()
            };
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
    let sr = split_sr_means(runs, "forefly")?;
    let shuffled = split_sr_means(runs, "forefly_shuffled")?;
    let blank = split_sr_means(runs, "forefly_blank")?;
    let collided = mean(&per_seed(
        runs,
        &["outcomes", "forefly", "all", "full", "collided"],
    )?);
    let sees = blank.iter().zip(&sr).all(|(b, t)| *b <= t / 3.0);
    let reads = shuffled.iter().zip(&sr).all(|(x, t)| *x <= t / 2.0);
    let uses = match (sees, reads) {
        (true, true) => "it uses both its views and its instruction's words",
        (true, false) => "it uses its views, but not yet its instruction's words",
        (false, true) => "it uses its instruction's words, but not its views",
        (false, false) => "it uses neither its views nor its instruction's words",
    };
    let flown = if reflex_guarded(runs) {
        "every action guarded by the depth reflex (a hand-written rule, outside issue 17's rules)"
    } else {
        "its network's actions flown as they are (no reflex)"
    };
    Ok(format!(
        "At today's default, with no landing notice in a world of distractors and {flown}, the tiny agent \
         reaches a mean SR of {} % (seen / unseen_map / unseen_object, seeds {}, `{}`), {collided:.1} % \
         of its episodes colliding; with another episode's instruction {} %, with blank views {} %: \
         {uses} (issue 17 asks for {} % and at most half with another's words; \
         [docs/results.md](docs/results.md)).\n",
        slash(&sr, 1),
        seed_list(runs, ", "),
        runs.commit,
        slash(&shuffled, 1),
        slash(&blank, 1),
        slash(&MEAN_SR_BAR, 0),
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

    #[test]
    fn a_set_flown_behind_the_reflex_says_so() {
        let mut s = test_set(&[50.0, 70.0]);
        // Runs from before the reflex record none.
        assert!(!reflex_guarded(&s));
        s.seeds[1].1["run"]["reflex"] = "none".into();
        assert!(!reflex_guarded(&s));
        s.seeds[0].1["eval"] = serde_json::json!({"reflex": "depth"});
        assert!(reflex_guarded(&s));
        s.seeds[0].1["eval"]["reflex"] = "none".into();
        s.seeds[1].1["run"]["reflex"] = "depth".into();
        assert!(reflex_guarded(&s));
    }
}
