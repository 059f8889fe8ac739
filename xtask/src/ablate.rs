//! `cargo xtask ablate`: the variants of the paper's Table 3 (components) and
//! Table 5 (FGAR design), trained and evaluated on the same demonstrations,
//! the same frozen encoder and the same seed, and both tables printed.
//!
//! Table 3 rows without FGAR use the MLP head, as the paper's do ("future
//! state prediction alone is insufficient"); its last row is the full model,
//! which is also Table 5's FGAR row, and Table 5's MLP row is Table 3's
//! "+ query priming" row, so eight variants cover both tables. `--seeds 0,1`
//! repeats everything per seed (data, encoder, initialisation) and prints
//! mean ± std over the seeds.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;
use burn::module::Module;
use forefly_metrics::{Group, Report, Subset, variant_table};
use forefly_model::{ForeFlyConfig, HeadVariant};
use forefly_train::{EvalSet, Run, RunConfig, RunLog, evaluate_model, write_policy_episodes};
use serde_json::json;

use crate::cli::{Bars, mean_std};

#[derive(clap::Args, Debug)]
#[command(allow_negative_numbers = true)]
pub(crate) struct Args {
    /// Training and evaluation options, shared by every variant.
    #[command(flatten)]
    train: crate::cli::RunArgs,
    /// Also run the DAgger rounds (`--dagger-rounds`) for every variant; off
    /// by default, so the tables compare the architectures on the same data.
    #[arg(long)]
    dagger: bool,
    /// Comma-separated variant keys to run (default: all eight).
    #[arg(long)]
    only: Option<String>,
    /// Run once per seed (comma-separated; replaces --seed), each into
    /// `<out>/s<seed>`, then print mean ± std over the seeds.
    #[arg(long, value_delimiter = ',')]
    seeds: Vec<u64>,
}

/// `(key, label, config)` of every variant.
fn variants(base: &ForeFlyConfig) -> Vec<(&'static str, &'static str, ForeFlyConfig)> {
    let v = |proximal: bool, route: bool, priming: bool, head: HeadVariant| {
        base.clone()
            .with_proximal(proximal)
            .with_route_critical(route)
            .with_priming(priming)
            .with_head(head)
    };
    use HeadVariant::{DirectDualFuture, Fgar, FgarNoBias, Mlp};
    vec![
        (
            "baseline",
            "Baseline (no foresight)",
            v(false, false, false, Mlp),
        ),
        ("proximal", "Proximal only", v(true, false, false, Mlp)),
        ("route", "Route-critical only", v(false, true, false, Mlp)),
        ("dual", "Dual-horizon", v(true, true, false, Mlp)),
        (
            "priming",
            "+ Query priming (MLP head)",
            v(true, true, true, Mlp),
        ),
        (
            "ddf",
            "Direct Dual-Future",
            v(true, true, true, DirectDualFuture),
        ),
        (
            "fgar_nobias",
            "FGAR w/o B^c",
            v(true, true, true, FgarNoBias),
        ),
        ("full", "+ FGAR (full ForeFly)", v(true, true, true, Fgar)),
    ]
}

pub(crate) fn run(args: &Args) -> Result<()> {
    if args.seeds.is_empty() {
        return run_seed(args, &args.train).map(|_| ());
    }
    let mut per_seed = Vec::new();
    for &seed in &args.seeds {
        let mut t = args.train.clone();
        t.seed = seed;
        t.out = Some(
            args.train
                .out
                .clone()
                .unwrap_or_else(|| PathBuf::from("runs").join(format!("ablate-{}", t.preset)))
                .join(format!("s{seed}")),
        );
        per_seed.push(run_seed(args, &t)?);
    }
    print!(
        "\nOver seeds {:?}\n\n{}",
        args.seeds,
        seeds_table(&per_seed)
    );
    Ok(())
}

/// SR and NE (mean ± std over seeds) of every variant, seen and unseen.
fn seeds_table(per_seed: &[Vec<(&'static str, &'static str, Report)>]) -> String {
    let mut s = String::from(
        "| Variant | seeds | Seen SR↑ | Seen NE↓ | Unseen SR↑ | Unseen NE↓ |\n|---|---:|---:|---:|---:|---:|\n",
    );
    let Some(first) = per_seed.first() else {
        return s;
    };
    for (key, label, _) in first {
        let pick = |g: Group, k: &str| -> Vec<f64> {
            per_seed
                .iter()
                .filter_map(|runs| runs.iter().find(|(k2, _, _)| k2 == key))
                .filter_map(|(_, _, r)| r.value(g, Subset::Full, k))
                .collect()
        };
        let n = pick(Group::Seen, "sr").len();
        let _ = writeln!(
            s,
            "| {label} | {n} | {} | {} | {} | {} |",
            mean_std(&pick(Group::Seen, "sr")),
            mean_std(&pick(Group::Seen, "ne")),
            mean_std(&pick(Group::Unseen, "sr")),
            mean_std(&pick(Group::Unseen, "ne")),
        );
    }
    s
}

/// Every selected variant at `t`'s seed: trained, evaluated, both tables
/// printed and `ablation.json` written; the reports in variant order.
///
/// `ablation.json` is rewritten as each variant finishes, with
/// `run.complete` false until the last one, so a run cut off part way still
/// leaves the reports of the variants it finished.
fn run_seed(
    args: &Args,
    t: &crate::cli::RunArgs,
) -> Result<Vec<(&'static str, &'static str, Report)>> {
    let started = Instant::now();
    let config = RunConfig {
        dagger_rounds: if args.dagger { t.dagger_rounds } else { 0 },
        ..t.config()?
    };
    let base = config.model_config()?;
    let dev = t.devices()?;
    let out = t
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(format!("ablate-{}-s{}", t.preset, t.seed)));
    // One writer per ablation folder (its variants run inside it).
    let _lock = forefly_train::RunLock::acquire(&out)?;
    eprintln!("ablation folder {}", out.display());
    let bars = Bars::default();
    let run = Run {
        config: &config,
        devices: &dev,
        out: &out,
        resume: false,
        observer: &bars,
    };
    let mut log = RunLog::open(&out.join("prepare.jsonl"), |_| false)?;
    if let Some(dir) = &config.data
        && forefly_data::Dataset::open(dir)?.layout() != forefly_data::DatasetLayout::Episodes
    {
        anyhow::bail!(
            "ablate compares the variants closed loop in the built-in world: train on TravelUAV data with `cargo xtask train --data` and compare them with `cargo xtask eval --data`"
        );
    }
    let prep = run.prepare(&base, &mut log)?;
    let only: Option<Vec<&str>> = args.only.as_deref().map(|s| s.split(',').collect());
    let specs = EvalSet::all(t.eval_episodes).specs()?;
    let mut done: Vec<(&'static str, &'static str, Report)> = Vec::new();
    let mut results = serde_json::Map::new();
    for (key, label, cfg) in variants(&base) {
        if only.as_ref().is_some_and(|o| !o.contains(&key)) {
            continue;
        }
        let clock = Instant::now();
        let dir = out.join(key);
        std::fs::create_dir_all(&dir)?;
        let mut log = RunLog::open(&dir.join("train.jsonl"), |_| false)?;
        let model = Run { out: &dir, ..run }.train_model(&cfg, &prep, &mut log)?;
        let eps = evaluate_model(
            &model.valid(),
            &prep.tokenizer,
            &specs,
            config.reflex,
            &dev.plain,
            &bars,
            key,
        )?;
        let report = write_policy_episodes(&dir, "forefly", &eps)?.metrics;
        eprintln!("{key}: {:.0} s", clock.elapsed().as_secs_f64());
        results.insert(
            key.into(),
            json!({"label": label, "report": report.to_json()}),
        );
        done.push((key, label, report));
        write_summary(&out, &results, t, &config, started, false)?;
    }
    let pick = |keys: &[&str]| -> String {
        let rows: Vec<(&str, &Report)> = keys
            .iter()
            .filter_map(|k| done.iter().find(|(key, _, _)| key == k))
            .map(|(_, label, r)| (*label, r))
            .collect();
        variant_table(&rows)
    };
    let table3 = pick(&["baseline", "proximal", "route", "dual", "priming", "full"]);
    let table5 = pick(&["priming", "ddf", "fgar_nobias", "full"]);
    let path = write_summary(&out, &results, t, &config, started, true)?;
    print!("Table 3 (components)\n\n{table3}\nTable 5 (FGAR design)\n\n{table5}");
    eprintln!(
        "{} variants in {:.0} s; {}",
        done.len(),
        started.elapsed().as_secs_f64(),
        path.display()
    );
    Ok(done)
}

/// Writes `<out>/ablation.json` atomically: the reports in `results` and a
/// `run` entry with the run's settings, its seconds so far and whether every
/// selected variant is in (`complete`). Returns the path.
fn write_summary(
    out: &std::path::Path,
    results: &serde_json::Map<String, serde_json::Value>,
    t: &crate::cli::RunArgs,
    config: &RunConfig,
    started: Instant,
    complete: bool,
) -> Result<PathBuf> {
    let mut all = results.clone();
    all.insert(
        "run".into(),
        json!({"preset": t.preset.as_str(), "episodes": t.episodes, "eval_episodes": t.eval_episodes,
               "epochs": t.epochs, "dagger_rounds": config.dagger_rounds,
               "seed": t.seed, "complete": complete,
               "seconds": started.elapsed().as_secs_f64()}),
    );
    let path = out.join("ablation.json");
    forefly_metrics::write_atomic(
        &path,
        serde_json::to_string_pretty(&serde_json::Value::Object(all))?.as_bytes(),
    )
    .map_err(|e| anyhow::anyhow!("writing {}: {e}", path.display()))?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_eight_variants_cover_both_tables_once() {
        let v = variants(&ForeFlyConfig::tiny());
        assert_eq!(v.len(), 8);
        for (i, (k, _, c)) in v.iter().enumerate() {
            for (k2, _, c2) in &v[i + 1..] {
                assert_ne!(k, k2);
                assert!(
                    (c.proximal, c.route_critical, c.priming, c.head)
                        != (c2.proximal, c2.route_critical, c2.priming, c2.head),
                    "{k} and {k2} are the same model"
                );
            }
        }
        let full = &v[7].2;
        assert!(full.proximal && full.route_critical && full.priming);
        assert_eq!(full.head, HeadVariant::Fgar);
        assert!(!v[0].2.proximal && !v[0].2.route_critical);
    }

    /// A run cut off after its first variant still leaves that variant's
    /// report, marked incomplete; the last write marks it complete.
    #[test]
    fn the_summary_is_written_after_every_variant() {
        use clap::Parser;
        #[derive(Parser)]
        struct Cmd {
            #[command(flatten)]
            args: Args,
        }
        let cmd = Cmd::try_parse_from(["ablate", "--seed", "7"]).expect("the flags parse");
        let t = &cmd.args.train;
        let config = t.config().expect("the default configuration");
        let out = forefly_testkit::files::Scratch::dir("ablate-summary");
        let read = |path: &std::path::Path| -> serde_json::Value {
            let text = std::fs::read_to_string(path).expect("ablation.json is there");
            serde_json::from_str(&text).expect("ablation.json is JSON")
        };
        let mut results = serde_json::Map::new();
        results.insert(
            "baseline".into(),
            json!({"label": "Baseline", "report": {}}),
        );
        let path = write_summary(&out, &results, t, &config, Instant::now(), false)
            .expect("the summary is written");
        let first = read(&path);
        assert_eq!(first["run"]["complete"], json!(false));
        assert_eq!(first["run"]["seed"], json!(7));
        assert_eq!(first["baseline"]["label"], json!("Baseline"));
        results.insert("full".into(), json!({"label": "Full", "report": {}}));
        write_summary(&out, &results, t, &config, Instant::now(), true)
            .expect("the summary is rewritten");
        let last = read(&path);
        assert_eq!(last["run"]["complete"], json!(true));
        assert_eq!(last["full"]["label"], json!("Full"));
        assert_eq!(last["baseline"]["label"], json!("Baseline"));
    }
}
