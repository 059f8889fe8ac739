//! `cargo xtask bench-step`: the wall time of one closed-loop step of one
//! episode (batch 1), as an agent flying alone pays it: the world's step
//! with its five views rendered (RGB and depth), `ψ` over those views, and
//! the model's forward on the state (memory samples, batch, read-back), on
//! a thread pool of `--threads` (one core by default). The same episodes
//! are flown `--rounds` times; the verdict reads the median round. The
//! target (issue 20; 10 ms before it) is 5 ms a step on one core.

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
    /// Times the episodes are flown, each a row; the verdict is on the
    /// median round's step time.
    #[arg(long, default_value_t = 3)]
    rounds: usize,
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
    if args.episodes == 0 || args.threads == 0 || args.lockstep == 0 || args.rounds == 0 {
        bail!("--episodes, --rounds, --threads and --lockstep must be at least 1");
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
    let mut rounds = Vec::with_capacity(args.rounds);
    for _ in 0..args.rounds {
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
        let states: usize = rollouts.iter().map(|r| r.poses.len()).sum();
        rounds.push(Round {
            t,
            cores,
            episodes: rollouts.len(),
            states,
        });
    }
    println!("{}", table(&what, args, &rounds));
    let mut order: Vec<&Round> = rounds.iter().collect();
    order.sort_by(|a, b| a.step_ms().total_cmp(&b.step_ms()));
    let median = order[order.len() / 2];
    if args.lockstep > 1 {
        // Each episode's states, its first observation and every step's.
        let per = |s: f64| 1e3 * s / median.states as f64;
        let t = &median.t;
        println!(
            "\nmedian round: {} episode states in {} lockstep steps of up to {}: per state world {:.2} ms, ψ {:.2}, policy {:.2}, all {:.2}",
            median.states,
            t.steps,
            args.lockstep,
            per(t.world_s),
            per(t.encode_s),
            per(t.policy_s),
            per(t.total_s())
        );
    }
    let step_ms = median.step_ms();
    println!(
        "\n{:.2} ms a step (median of {} rounds) against the target of {TARGET_MS} ms on one core: {}",
        step_ms,
        rounds.len(),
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

/// One timed flight of the episodes.
struct Round {
    t: FlightTimes,
    cores: f64,
    episodes: usize,
    states: usize,
}

impl Round {
    fn ms(&self, s: f64) -> f64 {
        1e3 * s / self.t.steps as f64
    }

    fn step_ms(&self) -> f64 {
        self.ms(self.t.total_s())
    }
}

fn table(what: &str, args: &Args, rounds: &[Round]) -> String {
    let mut out = String::from(
        "| model | device | threads | round | episodes | steps | world + 5 views (ms) | ψ (ms) | policy (ms) | step (ms) | cores busy |\n\
         |---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    );
    for (i, r) in rounds.iter().enumerate() {
        out.push_str(&format!(
            "\n| {what} | {} | {} | {} | {} | {} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} |",
            args.device,
            args.threads,
            i + 1,
            r.episodes,
            r.t.steps,
            r.ms(r.t.world_s),
            r.ms(r.t.encode_s),
            r.ms(r.t.policy_s),
            r.step_ms(),
            r.cores,
        ));
    }
    out
}
