//! `cargo xtask bench-metrics --episodes F.jsonl`: the paper-style table of
//! NE/SR/OSR/SPL per split group and Full/Easy/Hard, optionally as JSON, and
//! how the episodes ended (success, stopped far, collided, timed out).

use std::io::BufReader;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use forefly_metrics::{Evaluation, Protocol, outcome_metrics, read_episodes};

#[derive(clap::Args, Debug)]
#[command(allow_negative_numbers = true)]
pub(crate) struct Args {
    /// Episodes, one JSON object per line.
    #[arg(long)]
    episodes: PathBuf,
    /// Success radius r, metres.
    #[arg(long, default_value_t = 20.0)]
    radius: f64,
    /// Ground-truth path length beyond which an episode is Hard, metres.
    #[arg(long, default_value_t = 250.0)]
    hard_from: f64,
    /// Also write the report as JSON to this file.
    #[arg(long)]
    json: Option<PathBuf>,
}

pub(crate) fn run(args: &Args) -> Result<()> {
    let path = &args.episodes;
    if let Some(out) = &args.json
        && same_file(path, out)
    {
        bail!(
            "--json {} is the --episodes input: writing the report there would overwrite the episodes",
            out.display()
        );
    }
    let (file, _) = forefly_metrics::open_regular(path)
        .with_context(|| format!("opening {}", path.display()))?;
    let episodes =
        read_episodes(BufReader::new(file)).with_context(|| format!("in {}", path.display()))?;
    if episodes.is_empty() {
        bail!(
            "{}: no episodes (an empty file, or blank lines only)",
            path.display()
        );
    }
    let protocol = Protocol {
        success_radius_m: args.radius,
        hard_from_m: args.hard_from,
    };
    let mut eval = Evaluation::new(protocol)?;
    let mut ends = Evaluation::with_metrics(protocol, outcome_metrics())?;
    for (line, ep) in &episodes {
        eval.add(ep)
            .with_context(|| format!("in {}, line {line}", path.display()))?;
        ends.add(ep)?;
    }
    let report = eval.report();
    eprintln!("{} episodes from {}", episodes.len(), path.display());
    print!("{}", report.to_markdown());
    print!(
        "\nHow the episodes ended (%)\n\n{}",
        ends.report().to_markdown()
    );
    if let Some(out) = &args.json {
        let text = serde_json::to_string_pretty(&report.to_json())?;
        std::fs::write(out, text + "\n").with_context(|| format!("writing {}", out.display()))?;
        eprintln!("wrote {}", out.display());
    }
    Ok(())
}

/// Whether `a` and `b` name one file (both exist and resolve to one path,
/// or are spelt alike).
fn same_file(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(x), Ok(y)) => x == y,
        _ => a == b,
    }
}
