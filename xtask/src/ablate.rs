//! `cargo xtask ablate`: the variants of the paper's Table 3 (components) and
//! Table 5 (FGAR design), trained and evaluated on the same demonstrations,
//! the same frozen encoder and the same seed, and both tables printed.
//!
//! Table 3 rows without FGAR use the MLP head, as the paper's do ("future
//! state prediction alone is insufficient"); its last row is the full model,
//! which is also Table 5's FGAR row, and Table 5's MLP row is Table 3's
//! "+ query priming" row, so eight variants cover both tables.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;
use burn::module::Module;
use forefly_metrics::{Group, Report, Split, Subset};
use forefly_model::{ForeFlyConfig, HeadVariant};
use serde_json::json;

use crate::train::{Log, devices, eval_model, model_config, prepare, train_model, write_episodes};

#[derive(clap::Args, Debug)]
pub(crate) struct Args {
    /// Training and evaluation options, shared by every variant.
    #[command(flatten)]
    train: crate::train::Args,
    /// Also run the DAgger rounds (`--dagger-rounds`) for every variant; off
    /// by default, so the tables compare the architectures on the same data.
    #[arg(long)]
    dagger: bool,
    /// Comma-separated variant keys to run (default: all eight).
    #[arg(long)]
    only: Option<String>,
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

fn row(label: &str, r: &Report) -> String {
    let v = |g: Group, k: &str| {
        r.value(g, Subset::Full, k)
            .map_or("–".to_string(), |x| format!("{x:.2}"))
    };
    format!(
        "| {label} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
        v(Group::Seen, "ne"),
        v(Group::Seen, "sr"),
        v(Group::Seen, "osr"),
        v(Group::Seen, "spl"),
        v(Group::Unseen, "ne"),
        v(Group::Unseen, "sr"),
        v(Group::Unseen, "osr"),
        v(Group::Unseen, "spl"),
    )
}

const HEADER: &str = "| Variant | Seen NE↓ | Seen SR↑ | Seen OSR↑ | Seen SPL↑ | Unseen NE↓ | Unseen SR↑ | Unseen OSR↑ | Unseen SPL↑ |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|\n";

pub(crate) fn run(args: &Args) -> Result<()> {
    let started = Instant::now();
    let t = &args.train;
    let base = model_config(t)?;
    let dev = devices(&t.device)?;
    let out = t
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(format!("ablate-{}-s{}", t.preset, t.seed)));
    std::fs::create_dir_all(&out)?;
    eprintln!("ablation folder {}", out.display());
    let mut log = Log::open(&out.join("prepare.jsonl"), |_| false)?;
    let prep = prepare(t, &base, &dev, &out, &mut log)?;
    let only: Option<Vec<&str>> = args.only.as_deref().map(|s| s.split(',').collect());
    let mut done: Vec<(&str, &str, Report)> = Vec::new();
    let mut results = serde_json::Map::new();
    for (key, label, cfg) in variants(&base) {
        if only.as_ref().is_some_and(|o| !o.contains(&key)) {
            continue;
        }
        let clock = Instant::now();
        let dir = out.join(key);
        std::fs::create_dir_all(&dir)?;
        let mut log = Log::open(&dir.join("train.jsonl"), |_| false)?;
        let variant_args = crate::train::Args {
            dagger_rounds: if args.dagger { t.dagger_rounds } else { 0 },
            ..t.clone()
        };
        let model = train_model(&variant_args, &cfg, &prep, &dev, &dir, &mut log)?;
        let eps = eval_model(
            &model.valid(),
            &prep.tokenizer,
            &Split::ALL,
            t.eval_episodes,
            &dev.plain,
            key,
        )?;
        let report = write_episodes(&dir, "forefly", &eps)?;
        eprintln!("{key}: {:.0} s", clock.elapsed().as_secs_f64());
        results.insert(
            key.into(),
            json!({"label": label, "report": report.to_json()}),
        );
        done.push((key, label, report));
    }
    let pick = |keys: &[&str]| -> String {
        let mut s = String::from(HEADER);
        for k in keys {
            if let Some((_, label, r)) = done.iter().find(|(key, _, _)| key == k) {
                s.push_str(&row(label, r));
            }
        }
        s
    };
    let table3 = pick(&["baseline", "proximal", "route", "dual", "priming", "full"]);
    let table5 = pick(&["priming", "ddf", "fgar_nobias", "full"]);
    results.insert(
        "run".into(),
        json!({"preset": t.preset, "episodes": t.episodes, "eval_episodes": t.eval_episodes,
               "epochs": t.epochs, "dagger_rounds": if args.dagger { t.dagger_rounds } else { 0 },
               "seed": t.seed,
               "seconds": started.elapsed().as_secs_f64()}),
    );
    forefly_model::write_atomic(
        &out.join("ablation.json"),
        serde_json::to_string_pretty(&serde_json::Value::Object(results))?.as_bytes(),
    )?;
    print!("Table 3 (components)\n\n{table3}\nTable 5 (FGAR design)\n\n{table5}");
    eprintln!(
        "{} variants in {:.0} s; {}",
        done.len(),
        started.elapsed().as_secs_f64(),
        out.join("ablation.json").display()
    );
    Ok(())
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
}
