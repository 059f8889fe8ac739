//! `cargo xtask eval --checkpoint DIR` (a trained ForeFly) or `--policy
//! random|fixed|expert`: closed-loop episodes in the built-in world, written
//! in the `bench-metrics` format, and the table.

use std::path::PathBuf;

use anyhow::{Context, Result};
use forefly_metrics::{Evaluation, Protocol, outcome_metrics, write_episodes};
use forefly_model::InstructionTokenizer;
use forefly_train::{Baseline, EvalSet, evaluate_baseline, evaluate_model, report};

use crate::cli::{Bars, devices, parse_splits};

#[derive(clap::Args, Debug)]
#[command(allow_negative_numbers = true)]
pub(crate) struct Args {
    /// A trained ForeFly checkpoint folder (config.json + model.safetensors),
    /// e.g. runs/train-tiny-s0/model; without it, --policy is evaluated.
    #[arg(long)]
    checkpoint: Option<PathBuf>,
    /// Baseline policy when no --checkpoint is given: random, fixed,
    /// bearing (the guidance token's navigation aids alone) or expert.
    #[arg(long, default_value = "expert")]
    policy: Baseline,
    /// Device for --checkpoint: flex, ndarray or wgpu.
    #[arg(long, default_value = "flex")]
    device: String,
    /// Split: seen, unseen_map, unseen_object, or all.
    #[arg(long, default_value = "all")]
    split: String,
    /// Episodes per split.
    #[arg(long, default_value_t = 20)]
    episodes: usize,
    /// Seed of the random policy.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Write the episodes (JSONL, bench-metrics format) here.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Success radius, metres (finite, >= 0).
    #[arg(long, default_value_t = 20.0)]
    radius: f64,
}

pub(crate) fn run(args: &Args) -> Result<()> {
    let set = EvalSet {
        splits: parse_splits(&args.split)?,
        per_split: args.episodes,
    };
    let protocol = Protocol {
        success_radius_m: args.radius,
        ..Protocol::default()
    };
    protocol.validate()?;
    let specs = set.specs()?;
    let bars = Bars::default();
    let started = std::time::Instant::now();
    let episodes = match &args.checkpoint {
        Some(dir) => {
            let device = devices(&args.device)?.plain;
            let (_, model) = forefly_model::load_checkpoint(dir, &device)
                .with_context(|| format!("loading {}", dir.display()))?;
            let tokenizer = InstructionTokenizer::builtin()?;
            evaluate_model(&model, &tokenizer, &specs, &device, &bars, "forefly")?
        }
        None => evaluate_baseline(args.policy, &specs, args.seed, &bars)?,
    };
    let report = report(&episodes, protocol)?;
    if let Some(p) = &args.out {
        let file = std::fs::File::create(p).with_context(|| format!("creating {}", p.display()))?;
        write_episodes(std::io::BufWriter::new(file), &episodes)
            .with_context(|| format!("writing {}", p.display()))?;
        eprintln!("wrote {}", p.display());
    }
    eprintln!(
        "{} episodes in {:.1} s",
        episodes.len(),
        started.elapsed().as_secs_f64()
    );
    print!("{}", report.to_markdown());
    let mut ends = Evaluation::with_metrics(protocol, outcome_metrics())?;
    for e in &episodes {
        ends.add(e)?;
    }
    // As bench-metrics prints it, so the two tables of an episodes file agree.
    print!(
        "\nHow the episodes ended (%)\n\n{}",
        ends.report().to_markdown()
    );
    Ok(())
}
