//! `cargo xtask train`: [`forefly_train::train_and_evaluate`] from flags,
//! with progress bars, `loss.png` and the results table; `--seeds 0,1,2`
//! runs it once per seed and prints mean ± std over the seeds.
//!
//! Everything lands in `--out`: checkpoints (resumable with `--resume`), the
//! JSONL log, `loss.png`, `model/` (config + safetensors), the episodes of
//! every evaluated policy and `results.json`.

use std::fmt::Write as _;

use anyhow::Result;
use forefly_metrics::{Group, Report, Subset, outcome_table, policy_table};
use forefly_train::{PolicyReport, RunOutcome, TrainError, train_and_evaluate};

use crate::chart::plot_losses;
use crate::cli::{Bars, RunArgs, mean_std};

#[derive(clap::Args, Debug)]
#[command(allow_negative_numbers = true)]
pub(crate) struct Args {
    /// The run's options.
    #[command(flatten)]
    run: RunArgs,
    /// Run once per seed (comma-separated, e.g. 0,1,2; replaces --seed),
    /// each into its own folder (`--out`/s<seed>, by default
    /// runs/train-<preset>-s<seed>), then print mean ± std over the seeds.
    #[arg(long, value_delimiter = ',')]
    seeds: Vec<u64>,
}

pub(crate) fn run(args: &Args) -> Result<()> {
    if args.seeds.is_empty() {
        return run_one(&args.run).map(|_| ());
    }
    let mut runs = Vec::with_capacity(args.seeds.len());
    for &seed in &args.seeds {
        let mut one = args.run.clone();
        one.seed = seed;
        one.out = args.run.out.as_ref().map(|o| o.join(format!("s{seed}")));
        runs.push(run_one(&one)?);
    }
    print!("\nOver seeds {:?}\n\n{}", args.seeds, seeds_table(&runs));
    Ok(())
}

/// SR, NE and the collision share of every policy and split, over runs.
fn seeds_table(runs: &[RunOutcome]) -> String {
    let mut s = String::from(
        "| Policy | Split | seeds | SR↑ (%) | NE↓ (m) | collided (%) |\n|---|---|---:|---:|---:|---:|\n",
    );
    let Some(first) = runs.first() else {
        return s;
    };
    for (name, _) in &first.reports {
        for g in [Group::Seen, Group::UnseenMap, Group::UnseenObject] {
            let pick = |f: &dyn Fn(&PolicyReport) -> Option<f64>| -> Vec<f64> {
                runs.iter()
                    .filter_map(|r| r.reports.iter().find(|(n, _)| n == name))
                    .filter_map(|(_, r)| f(r))
                    .collect()
            };
            let sr = pick(&|r| r.metrics.value(g, Subset::Full, "sr"));
            let ne = pick(&|r| r.metrics.value(g, Subset::Full, "ne"));
            let hit = pick(&|r| r.outcomes.value(g, Subset::Full, "collided"));
            let _ = writeln!(
                s,
                "| {name} | {} | {} | {} | {} | {} |",
                g.as_str(),
                sr.len(),
                mean_std(&sr),
                mean_std(&ne),
                mean_std(&hit)
            );
        }
    }
    s
}

fn run_one(args: &RunArgs) -> Result<RunOutcome> {
    let config = args.config()?;
    let dev = args.devices()?;
    let out = args.out.clone().unwrap_or_else(|| config.default_out());
    eprintln!(
        "run folder {} (resume with: cargo xtask train --resume --out {} ...same options)",
        out.display(),
        out.display()
    );
    let bars = Bars::default();
    let outcome = match train_and_evaluate(&config, &dev, &out, args.resume, &bars) {
        Ok(o) => o,
        Err(e @ TrainError::RunExists { .. }) => {
            anyhow::bail!("{e} (pass --resume to continue it, or another --out)")
        }
        Err(e) => return Err(e.into()),
    };
    let png = out.join("loss.png");
    plot_losses(&outcome.log, &png)?;
    eprintln!("wrote {} and {}", outcome.log.display(), png.display());
    if !outcome.reports.is_empty() {
        let rows = |f: fn(&PolicyReport) -> &Report| -> Vec<(&str, &Report)> {
            outcome
                .reports
                .iter()
                .map(|(n, r)| (n.as_str(), f(r)))
                .collect()
        };
        print!("{}", policy_table(&rows(|r| &r.metrics)));
        print!(
            "\nHow the episodes ended\n\n{}",
            outcome_table(&rows(|r| &r.outcomes))
        );
    }
    Ok(outcome)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_and_sample_std() {
        assert_eq!(mean_std(&[]), "–");
        assert_eq!(mean_std(&[3.0]), "3.00 ± 0.00");
        // mean 2, sample variance ((1)^2 + 0 + (1)^2) / 2 = 1.
        assert_eq!(mean_std(&[1.0, 2.0, 3.0]), "2.00 ± 1.00");
        assert!(seeds_table(&[]).starts_with("| Policy |"));
    }
}
