//! `cargo xtask eval --checkpoint DIR` (a trained ForeFly) or `--policy
//! random|fixed|expert`: closed-loop episodes in the built-in world, written
//! in the `bench-metrics` format, and the table.

use std::io::Write;
use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use forefly_metrics::{Evaluation, Protocol, Split, episode_to_json};
use forefly_sim::{
    EnvConfig, ExpertPolicy, FixedPolicy, Policy, Purpose, RandomPolicy, SimEnv, find_episode,
    rollout,
};
use indicatif::{ProgressBar, ProgressStyle};

#[derive(clap::Args, Debug)]
pub(crate) struct Args {
    /// Baseline policy: random, fixed or expert (ignored with --checkpoint).
    #[arg(long, default_value = "expert")]
    policy: String,
    /// A ForeFly checkpoint folder (config.json + model.safetensors), e.g.
    /// runs/train-small-s0/model.
    #[arg(long)]
    checkpoint: Option<PathBuf>,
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
    /// Success radius, metres.
    #[arg(long, default_value_t = 20.0)]
    radius: f64,
}

/// The splits named by `--split`.
pub(crate) fn parse_splits(name: &str) -> Result<Vec<Split>> {
    if name == "all" {
        return Ok(Split::ALL.to_vec());
    }
    match Split::from_name(name) {
        Some(s) => Ok(vec![s]),
        None => bail!("unknown split {name:?}: expected seen, unseen_map, unseen_object or all"),
    }
}

pub(crate) fn baseline(name: &str, seed: u64, env: &EnvConfig) -> Result<Box<dyn Policy>> {
    Ok(match name {
        "random" => Box::new(RandomPolicy::new(seed, env.uav.max_step_m)),
        "fixed" => Box::new(FixedPolicy::new(5.0)),
        "expert" => Box::new(ExpertPolicy::new()),
        other => bail!("unknown policy {other:?}: expected random, fixed or expert"),
    })
}

fn run_checkpoint(args: &Args, dir: &std::path::Path, splits: &[Split]) -> Result<()> {
    let device = crate::train::devices(&args.device)?.plain;
    let (_, model) = forefly_model::load_checkpoint(dir, &device)
        .with_context(|| format!("loading {}", dir.display()))?;
    let tokenizer = forefly_model::InstructionTokenizer::builtin()?;
    let started = std::time::Instant::now();
    let episodes = crate::train::eval_model(
        &model,
        &tokenizer,
        splits,
        args.episodes,
        &device,
        "forefly",
    )?;
    let mut eval = Evaluation::new(Protocol {
        success_radius_m: args.radius,
        ..Protocol::default()
    })?;
    for e in &episodes {
        eval.add(e)?;
    }
    if let Some(p) = &args.out {
        let mut w = std::io::BufWriter::new(
            std::fs::File::create(p).with_context(|| format!("creating {}", p.display()))?,
        );
        for e in &episodes {
            writeln!(w, "{}", episode_to_json(e))?;
        }
        w.flush()?;
        eprintln!("wrote {}", p.display());
    }
    eprintln!(
        "{} episodes in {:.1} s",
        episodes.len(),
        started.elapsed().as_secs_f64()
    );
    print!("{}", eval.report().to_markdown());
    Ok(())
}

pub(crate) fn progress(len: usize, what: &str) -> ProgressBar {
    let bar = ProgressBar::new(len as u64);
    bar.set_style(
        ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} {per_sec} eta {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar.set_message(what.to_owned());
    bar
}

pub(crate) fn run(args: &Args) -> Result<()> {
    let splits = parse_splits(&args.split)?;
    if let Some(dir) = &args.checkpoint {
        return run_checkpoint(args, dir, &splits);
    }
    let mut config = EnvConfig::default();
    let mut policy = baseline(&args.policy, args.seed, &config)?;
    config.render = policy.needs_views();
    let mut env = SimEnv::new(config)?;
    let mut eval = Evaluation::new(Protocol {
        success_radius_m: args.radius,
        ..Protocol::default()
    })?;
    let mut out = match &args.out {
        Some(p) => Some(std::io::BufWriter::new(
            std::fs::File::create(p).with_context(|| format!("creating {}", p.display()))?,
        )),
        None => None,
    };
    let bar = progress(splits.len() * args.episodes, policy.name());
    let started = std::time::Instant::now();
    for split in splits {
        for k in 0..args.episodes {
            let (_, spec) = find_episode(split, Purpose::Eval, k, |s, m| env.world_for(s, m))?;
            let record = rollout(&mut env, policy.as_mut(), &spec)
                .with_context(|| format!("episode {}", spec.id))?;
            eval.add(&record)?;
            if let Some(w) = out.as_mut() {
                writeln!(w, "{}", episode_to_json(&record))?;
            }
            bar.inc(1);
        }
    }
    bar.finish_and_clear();
    if let (Some(w), Some(p)) = (out.as_mut(), &args.out) {
        w.flush()?;
        eprintln!("wrote {}", p.display());
    }
    eprintln!(
        "{} episodes in {:.1} s",
        bar.position(),
        started.elapsed().as_secs_f64()
    );
    print!("{}", eval.report().to_markdown());
    Ok(())
}
