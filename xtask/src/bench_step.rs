//! `cargo xtask bench-step`: the wall time of one closed-loop step of one
//! episode (batch 1), as an agent flying alone pays it: the world's step
//! with its five views rendered (RGB and depth), `ψ` over those views, and
//! the model's forward on the state (memory samples, batch, read-back), on
//! a thread pool of `--threads` (one core by default). The target (issue
//! 20; 10 ms before it) is 5 ms a step on one core.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use forefly_metrics::Split;
use forefly_model::{ForeFly, InstructionTokenizer};
use forefly_train::{EvalSet, FlightConfig, FlightTimes, RunConfig, fly_timed};

use crate::cli::{cpu_seconds, devices};

/// The step time the throughput issue asks for, milliseconds on one core.
const TARGET_MS: f64 = 5.0;

#[derive(clap::Args, Debug)]
pub(crate) struct Args {
    /// A trained checkpoint folder (e.g. runs/train-tiny-s0/model); without
    /// it, the default run's tiny network with freshly initialised weights
    /// (the same work per step; its episodes end where its actions take it).
    #[arg(long)]
    checkpoint: Option<PathBuf>,
    /// Evaluation episodes of the seen split flown one after another (after
    /// one warm-up episode that is not counted).
    #[arg(long, default_value_t = 3)]
    episodes: usize,
    /// Threads of the pool the step runs on (burn's CPU kernels use it),
    /// and the parts the flight splits its world steps and forward into.
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Episodes flown in lockstep, one batched forward per step (1: an
    /// agent alone; 32: the evaluation's batches, with `--threads 2` the
    /// evaluation's split of the world steps and of the forward).
    #[arg(long, default_value_t = 1)]
    lockstep: usize,
    /// Device: flex or ndarray.
    #[arg(long, default_value = "flex")]
    device: String,
    /// Seed of the fresh weights (without --checkpoint).
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

pub(crate) fn run(args: &Args) -> Result<()> {
    if args.episodes == 0 || args.threads == 0 || args.lockstep == 0 {
        bail!("--episodes, --threads and --lockstep must be at least 1");
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads)
        .build()
        .context("building the thread pool")?;
    pool.install(|| measure(args))
}

fn measure(args: &Args) -> Result<()> {
    let device = devices(&args.device)?.plain;
    let (model, what): (ForeFly, String) = match &args.checkpoint {
        Some(dir) => {
            let (_, m) = forefly_model::load_checkpoint(dir, &device)
                .with_context(|| format!("loading {}", dir.display()))?;
            (m, dir.display().to_string())
        }
        None => {
            device.seed(args.seed);
            let m = RunConfig::default().model_config()?.init(&device)?;
            (m, "default tiny, fresh weights".to_owned())
        }
    };
    let tokenizer = InstructionTokenizer::builtin()?;
    let specs = EvalSet {
        splits: vec![Split::Seen],
        per_split: args.episodes + 1,
    }
    .specs()?;
    let config = FlightConfig {
        lockstep: args.lockstep,
        threads: args.threads,
        reflex: RunConfig::default().reflex,
        ..FlightConfig::for_model(&model)?
    };
    fly_timed(&model, &tokenizer, &specs[..1], &config, &device, |_| {})?;
    let cpu0 = cpu_seconds();
    let clock = Instant::now();
    let (rollouts, t) = fly_timed(&model, &tokenizer, &specs[1..], &config, &device, |_| {})?;
    let wall = clock.elapsed().as_secs_f64();
    let cores = match (cpu0, cpu_seconds()) {
        (Some(a), Some(b)) => (b - a) / wall,
        _ => f64::NAN,
    };
    if t.steps == 0 {
        bail!("the episodes took no step");
    }
    let ms = |s: f64| 1e3 * s / t.steps as f64;
    let step_ms = ms(t.total_s());
    println!("{}", table(&what, args, rollouts.len(), &t, cores));
    if args.lockstep > 1 {
        // Each episode's states, its first observation and every step's.
        let states: usize = rollouts.iter().map(|r| r.poses.len()).sum();
        let per = |s: f64| 1e3 * s / states as f64;
        println!(
            "\n{states} episode states in {} lockstep steps of up to {}: per state world {:.2} ms, ψ {:.2}, policy {:.2}, all {:.2}",
            t.steps,
            args.lockstep,
            per(t.world_s),
            per(t.encode_s),
            per(t.policy_s),
            per(t.total_s())
        );
    }
    println!(
        "\n{:.2} ms a step against the target of {TARGET_MS} ms on one core: {}",
        step_ms,
        if args.threads != 1 {
            "not comparable (run with --threads 1)"
        } else if step_ms <= TARGET_MS {
            "met"
        } else {
            "not met"
        }
    );
    Ok(())
}

fn table(what: &str, args: &Args, episodes: usize, t: &FlightTimes, cores: f64) -> String {
    let ms = |s: f64| 1e3 * s / t.steps as f64;
    format!(
        "| model | device | threads | episodes | steps | world + 5 views (ms) | ψ (ms) | policy (ms) | step (ms) | cores busy |\n\
         |---|---|---:|---:|---:|---:|---:|---:|---:|---:|\n\
         | {what} | {} | {} | {episodes} | {} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} |",
        args.device,
        args.threads,
        t.steps,
        ms(t.world_s),
        ms(t.encode_s),
        ms(t.policy_s),
        ms(t.total_s()),
        cores,
    )
}
