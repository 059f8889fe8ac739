//! `cargo xtask train`: [`forefly_train::train_and_evaluate`] from flags,
//! with progress bars, `loss.png` and the results table.
//!
//! Everything lands in `--out`: checkpoints (resumable with `--resume`), the
//! JSONL log, `loss.png`, `model/` (config + safetensors), the episodes of
//! every evaluated policy and `results.json`.

use anyhow::Result;
use forefly_metrics::{Report, outcome_table, policy_table};
use forefly_train::{PolicyReport, TrainError, train_and_evaluate};

use crate::chart::plot_losses;
use crate::cli::{Bars, RunArgs, devices};

pub(crate) fn run(args: &RunArgs) -> Result<()> {
    let config = args.config();
    let dev = devices(&args.device)?;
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
    Ok(())
}
