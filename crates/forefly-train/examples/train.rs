//! ForeFly trained and evaluated from Rust, as a user of the library meets
//! it: the tiny preset on 8 demonstrations, one epoch, no DAgger, 4
//! evaluation episodes per split, everything written to the folder given.
//!
//! ```sh
//! cargo run --release -p forefly-train --example train -- runs/example
//! ```
//!
//! Its `results.json` holds the same `"forefly"` report as
//! `cargo xtask train --episodes 8 --epochs 1 --dagger-rounds 0
//! --eval-episodes 4 --out DIR`: the CLI is this call with progress bars.

use forefly_model::DeviceChoice;
use forefly_train::{Devices, Observer, RunConfig, train_and_evaluate};

/// Prints the run's notes; progress bars are the CLI's business.
struct Notes;

impl Observer for Notes {
    fn note(&self, line: &str) {
        eprintln!("{line}");
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::env::args()
        .nth(1)
        .ok_or("usage: train OUT (the run folder)")?;
    let config = RunConfig {
        episodes: 8,
        epochs: 1.0,
        dagger_rounds: 0,
        eval_episodes: 4,
        ..RunConfig::default()
    };
    let devices = Devices::new(DeviceChoice::Flex)?;
    let outcome = train_and_evaluate(&config, &devices, out.as_ref(), false, &Notes)?;
    let rows: Vec<_> = outcome
        .reports
        .iter()
        .map(|(name, report)| (name.as_str(), &report.metrics))
        .collect();
    print!("{}", forefly_metrics::policy_table(&rows));
    Ok(())
}
