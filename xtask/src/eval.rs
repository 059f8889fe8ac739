//! `cargo xtask eval --checkpoint DIR` (a trained ForeFly) or `--policy
//! random|fixed|expert`: closed-loop episodes in the built-in world, written
//! in the `bench-metrics` format, and the table. With `--data DIR` the
//! checkpoint is scored open loop on a dataset folder's episodes instead
//! (those its run did not train on).

use std::collections::HashSet;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use forefly_data::Dataset;
use forefly_metrics::{Evaluation, Protocol, Split, outcome_metrics, write_episodes};
use forefly_model::InstructionTokenizer;
use forefly_sim::{PlannerConfig, Purpose, WorldCache};
use forefly_train::{
    Baseline, DataRecord, EvalSet, Inputs, Instructions, OpenLoop, Views, evaluate_baseline,
    evaluate_model_with, evaluate_recorded, report,
};

use crate::cli::{Bars, devices, parse_splits};

#[derive(clap::Args, Debug)]
#[command(allow_negative_numbers = true)]
pub(crate) struct Args {
    /// A trained ForeFly checkpoint folder (config.json + model.safetensors),
    /// e.g. runs/train-tiny-s0/model; without it, --policy is evaluated.
    #[arg(long)]
    checkpoint: Option<PathBuf>,
    /// Baseline policy when no --checkpoint is given: random, fixed,
    /// bearing (the guidance token's navigation aids alone), bearing-avoid
    /// (the aids and TravelUAV's depth rule; both stop on the ideal landing
    /// notice) or expert.
    #[arg(long, default_value = "expert")]
    policy: Baseline,
    /// With --checkpoint: the instruction each episode is flown with:
    /// `true`, or `shuffled` (another episode's of the same split whose
    /// target differs, the same pairing every run): does the model read?
    #[arg(long, default_value = "true")]
    instructions: Instructions,
    /// With --checkpoint: `rendered` views, or `blank` frames in their
    /// place (and in the memories built from them): does the model see?
    #[arg(long, default_value = "rendered")]
    views: Views,
    /// With --checkpoint: `none` (the default of `cargo xtask train`) flies
    /// the network's actions as they are; `depth` guards them with the depth
    /// reflex (a hand-written rule on its own depth views: outside issue
    /// 17's rules for the model's policy path).
    #[arg(long, default_value_t = forefly_train::RunConfig::default().reflex)]
    reflex: forefly_train::Reflex,
    /// Device for --checkpoint: flex, ndarray or wgpu.
    #[arg(long, default_value = "flex")]
    device: String,
    /// Split: seen, unseen_map, unseen_object, or all.
    #[arg(long, default_value = "all")]
    split: String,
    /// Episodes per split. A checkpoint's flights are reproducible bit for
    /// bit, and each split flies as a lockstep flight of its own, so
    /// `--episodes 100` repeats a training run's own evaluation, with
    /// `--split` too; another count gives each episode other batch
    /// neighbours (32 fly in lockstep), which changes the last bits of its
    /// actions and, now and then, how a closed-loop flight ends.
    #[arg(long, default_value_t = 20)]
    episodes: usize,
    /// Leave out the first N evaluation episodes of each split (those a
    /// training run flew: `--skip 100 --episodes 200` flies the 200 of
    /// `--episodes 300` that a default run did not).
    #[arg(long, default_value_t = 0)]
    skip: usize,
    /// Fly training-split episodes instead of evaluation ones: the
    /// `--episodes` that follow the first N of the training stream (a run
    /// trains on its first `--episodes` and holds out the next
    /// `--holdout-episodes`; give N at or past their sum for episodes it
    /// never saw). These are the episodes to tune on; the evaluation
    /// episodes are for final tables.
    #[arg(long)]
    training_after: Option<usize>,
    /// Seed of the random policy.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Write the episodes (JSONL, bench-metrics format) here.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Success radius, metres (finite, >= 0).
    #[arg(long, default_value_t = 20.0)]
    radius: f64,
    /// Score --checkpoint open loop on this dataset folder (gen-data or
    /// TravelUAV) instead of flying: direction and magnitude errors, stop
    /// precision and recall, the latent losses, per split. Episodes the
    /// checkpoint's run trained on (its data.json) are left out.
    #[arg(long)]
    data: Option<PathBuf>,
    /// Also write the figures as JSON here: with --data the open-loop
    /// figures; else `{"<policy>": metrics, "outcomes": {"<policy>": how
    /// the episodes ended}, "eval": the options}`, the layout of a training
    /// run's results.json (what `cargo xtask report` reads).
    #[arg(long)]
    json: Option<PathBuf>,
}

pub(crate) fn run(args: &Args) -> Result<()> {
    if let Some(data) = &args.data {
        return open_loop(args, data);
    }
    let protocol = Protocol {
        success_radius_m: args.radius,
        ..Protocol::default()
    };
    protocol.validate()?;
    let specs = match args.training_after {
        None => {
            let per_split = args.skip.checked_add(args.episodes).with_context(|| {
                format!(
                    "--skip {} + --episodes {} overflows",
                    args.skip, args.episodes
                )
            })?;
            let all = EvalSet {
                splits: parse_splits(&args.split)?,
                per_split,
            }
            .specs()?;
            all.chunks(per_split.max(1))
                .flat_map(|split| split.iter().skip(args.skip).cloned())
                .collect()
        }
        Some(after) => {
            if args.split != "all" && args.split != "seen" {
                bail!("--training-after flies the training split (seen); leave --split out");
            }
            if args.skip > 0 {
                bail!(
                    "--skip leaves out evaluation episodes; with --training-after, move N instead"
                );
            }
            let mut worlds = WorldCache::new(PlannerConfig::default());
            let end = after.checked_add(args.episodes).with_context(|| {
                format!(
                    "--training-after {after} + --episodes {} overflows",
                    args.episodes
                )
            })?;
            (after..end)
                .map(|k| Ok(worlds.episode(Split::Seen, Purpose::Train, k)?.1))
                .collect::<Result<Vec<_>>>()?
        }
    };
    let bars = Bars::default();
    let started = std::time::Instant::now();
    let episodes = match &args.checkpoint {
        Some(dir) => {
            let device = devices(&args.device)?.plain;
            let (_, model) = forefly_model::load_checkpoint(dir, &device)
                .with_context(|| format!("loading {}", dir.display()))?;
            let tokenizer = InstructionTokenizer::builtin()?;
            let inputs = Inputs {
                instructions: args.instructions,
                views: args.views,
            };
            evaluate_model_with(
                &model,
                &tokenizer,
                &specs,
                inputs,
                args.reflex,
                &device,
                &bars,
                "forefly",
            )?
        }
        None if args.instructions != Instructions::True || args.views != Views::Rendered => {
            bail!(
                "--instructions and --views are inputs of a trained model: give it with --checkpoint"
            )
        }
        None => evaluate_baseline(args.policy, &specs, args.seed, &bars)?,
    };
    let report = report(&episodes, protocol)?;
    let policy = match &args.checkpoint {
        Some(_) => format!(
            "forefly{}",
            Inputs {
                instructions: args.instructions,
                views: args.views,
            }
            .suffix()
        ),
        None => args.policy.to_string(),
    };
    if let Some(p) = &args.out {
        // Written whole or not at all (a signal or a full disk mid-write
        // leaves no half file under the name).
        let mut bytes = Vec::new();
        write_episodes(&mut bytes, &episodes)
            .and_then(|()| forefly_metrics::write_atomic(p, &bytes))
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
    let ends = ends.report();
    print!("\nHow the episodes ended (%)\n\n{}", ends.to_markdown());
    if let Some(p) = &args.json {
        let key = policy.replace('-', "_");
        let mut json = serde_json::Map::new();
        json.insert(key.clone(), report.to_json());
        json.insert(
            "outcomes".into(),
            serde_json::Value::Object([(key, ends.to_json())].into_iter().collect()),
        );
        json.insert(
            "eval".into(),
            serde_json::json!({
                    "checkpoint": args.checkpoint, "policy": policy, "split": args.split,
                    "skip": args.skip, "episodes": args.episodes,
                    "training_after": args.training_after, "radius_m": args.radius,
                    // How a checkpoint flew (none for a baseline).
                    "reflex": args.checkpoint.is_some().then_some(args.reflex),
                    "instructions": args.checkpoint.is_some()
                        .then(|| format!("{:?}", args.instructions).to_lowercase()),
                    "views": args.checkpoint.is_some()
                        .then(|| format!("{:?}", args.views).to_lowercase()),
            }),
        );
        let text = serde_json::to_string_pretty(&json)?;
        forefly_metrics::write_atomic(p, (text + "\n").as_bytes())
            .with_context(|| format!("writing {}", p.display()))?;
        eprintln!("wrote {}", p.display());
    }
    Ok(())
}

/// The episodes of `dataset` to score: those the checkpoint's run did not
/// train on, or all of them (flagged) when it trained on every one.
fn held_out(dataset: &Dataset, checkpoint: &Path) -> Result<(Vec<usize>, bool)> {
    let run = checkpoint.parent().unwrap_or(Path::new("."));
    let trained: HashSet<String> = DataRecord::load(run)?
        .map(|r| r.train.into_iter().collect())
        .unwrap_or_default();
    let fresh: Vec<usize> = dataset
        .entries()
        .iter()
        .enumerate()
        .filter(|(_, e)| !trained.contains(&e.id))
        .map(|(i, _)| i)
        .collect();
    if fresh.is_empty() {
        return Ok(((0..dataset.len()).collect(), true));
    }
    Ok((fresh, false))
}

fn open_loop(args: &Args, data: &Path) -> Result<()> {
    let Some(dir) = &args.checkpoint else {
        bail!("--data scores a trained model: give it with --checkpoint RUN/model");
    };
    let device = devices(&args.device)?.plain;
    let (_, model) = forefly_model::load_checkpoint(dir, &device)
        .with_context(|| format!("loading {}", dir.display()))?;
    let dataset = Dataset::open(data)?;
    let (indices, trained_on) = held_out(&dataset, dir)?;
    if trained_on {
        eprintln!(
            "every episode of {} was trained on by this checkpoint's run: these are training-set figures",
            data.display()
        );
    } else {
        eprintln!(
            "{} of the {} episodes of {} (the ones its run did not train on)",
            indices.len(),
            dataset.len(),
            data.display()
        );
    }
    let tokenizer = InstructionTokenizer::builtin()?;
    let started = std::time::Instant::now();
    let rows = evaluate_recorded(
        &model,
        &tokenizer,
        &dataset,
        &indices,
        &device,
        &Bars::default(),
    )?;
    eprintln!("scored in {:.1} s", started.elapsed().as_secs_f64());
    print!("{}", open_loop_table(&rows));
    let json = serde_json::json!({
        "checkpoint": dir, "data": data, "layout": dataset.layout().as_str(),
        "episodes": indices.len(), "trained_on": trained_on,
        "splits": rows.iter().map(|(k, v)| (k.clone(), serde_json::json!(v)))
            .collect::<serde_json::Map<_, _>>(),
    });
    let text = serde_json::to_string_pretty(&json)?;
    println!("\n{text}");
    if let Some(p) = &args.json {
        if p.exists() && std::fs::canonicalize(p).ok() == std::fs::canonicalize(data).ok() {
            bail!("--json {} is the dataset folder", p.display());
        }
        forefly_metrics::write_atomic(p, text.as_bytes())
            .with_context(|| format!("writing {}", p.display()))?;
        eprintln!("wrote {}", p.display());
    }
    Ok(())
}

/// The open-loop figures as a Markdown table, one row per split.
fn open_loop_table(rows: &[(String, OpenLoop)]) -> String {
    let mut s = String::from(
        "| Split | samples | direction err (deg) | at turns (deg) | magnitude err (m) | stop precision | stop recall | target-below precision | target-below recall | L_W | L_A |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for (name, o) in rows {
        let _ = writeln!(
            s,
            "| {name} | {} | {:.2} | {:.2} ({} turns) | {:.3} | {:.2} | {:.2} | {:.2} | {:.2} | {:.4} | {:.4} |",
            o.samples,
            o.direction_error_deg,
            o.turn_direction_error_deg,
            o.turns,
            o.magnitude_error_m,
            o.stop_precision,
            o.stop_recall,
            o.target_precision,
            o.target_recall,
            o.world_loss,
            o.action_loss
        );
    }
    s
}
