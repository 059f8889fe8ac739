//! `cargo xtask train`: ForeFly end to end on the built-in world.
//!
//! 1. expert demonstrations of the seen split, rendered in memory;
//! 2. `ψ` pretrained on the renders' free labels (per-cell semantics and
//!    depth), then frozen; every frame encoded once and cached;
//! 3. stage 1 (MLP head) and stage 2 (the configured head, FGAR by default),
//!    `L = L_W + L_A`, AdamW, warm-up + cosine, clipping;
//! 4. DAgger rounds: fly the policy on training episodes, label the visited
//!    states with the expert's action, train on the union;
//! 5. closed-loop evaluation on seen, unseen_map and unseen_object beside the
//!    Random and Fixed baselines.
//!
//! Everything lands in `--out`: checkpoints (resumable with `--resume`), the
//! JSONL log, `loss.png`, `model/` (config + safetensors), the episodes of
//! every evaluated policy and `results.json`.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use burn::module::Module;
use burn::tensor::Device;
use forefly_data::SampleConfig;
use forefly_losses::Objective;
use forefly_metrics::{Episode, Evaluation, Group, Protocol, Report, Split, Subset};
use forefly_model::{
    ActionHeadConfig, DeviceChoice, ForeFly, ForeFlyConfig, HeadVariant, InstructionTokenizer,
    VisualEncoder, load_weights, save_checkpoint, save_weights,
};
use forefly_sim::{EnvConfig, EpisodeSpec, Purpose, SemanticClass, SimEnv, World, find_episode};
use forefly_train::{
    BatchShape, Demo, EpisodeFeatures, GUIDANCE_DIMS, GuidanceConfig, PretrainConfig, Progress,
    Schedule, StageConfig, StepLog, TrainSet, corrected_demo, fly, latest_checkpoint,
    load_train_checkpoint, pretrain_encoder, run_stage, save_train_checkpoint,
};
use serde_json::{Value, json};

use crate::eval::{baseline, progress};

#[derive(clap::Args, Debug, Clone)]
pub(crate) struct Args {
    /// Model preset: tiny or small (small trains about 3x slower per sample:
    /// it does not fit the default run's 15-minute budget on 2 cores).
    #[arg(long, default_value = "tiny")]
    pub(crate) preset: String,
    /// Training demonstrations (seen split).
    #[arg(long, default_value_t = 200)]
    pub(crate) episodes: usize,
    /// Evaluation episodes per split (100: one success moves SR by 1 point).
    #[arg(long, default_value_t = 100)]
    pub(crate) eval_episodes: usize,
    /// Epochs of stage 2 over the demonstrations (stage 1 runs a third of them).
    #[arg(long, default_value_t = 3.0)]
    pub(crate) epochs: f64,
    /// Samples per step.
    #[arg(long, default_value_t = 16)]
    pub(crate) batch: usize,
    /// Peak learning rate.
    #[arg(long, default_value_t = 1e-3)]
    pub(crate) lr: f64,
    /// Encoder pretraining steps (64 views each).
    #[arg(long, default_value_t = 300)]
    pub(crate) pretrain_steps: usize,
    /// DAgger rounds after the two stages.
    #[arg(long, default_value_t = 2)]
    pub(crate) dagger_rounds: usize,
    /// Training episodes flown per DAgger round.
    #[arg(long, default_value_t = 60)]
    pub(crate) dagger_episodes: usize,
    /// DAgger keeps a flight's states until it is this far from the route, metres.
    #[arg(long, default_value_t = 25.0)]
    pub(crate) dagger_max_deviation: f64,
    /// Peak learning rate of the DAgger rounds (default: --lr).
    #[arg(long)]
    pub(crate) dagger_lr: Option<f64>,
    /// Epochs over the aggregated set per DAgger round.
    #[arg(long, default_value_t = 0.5)]
    pub(crate) dagger_epochs: f64,
    /// Device: flex, ndarray or wgpu.
    #[arg(long, default_value = "flex")]
    pub(crate) device: String,
    /// Seed of everything (data stream, initialisation, batch order).
    #[arg(long, default_value_t = 0)]
    pub(crate) seed: u64,
    /// Run folder (default: runs/train-<preset>-s<seed>).
    #[arg(long)]
    pub(crate) out: Option<PathBuf>,
    /// Continue the run in --out from its latest checkpoint.
    #[arg(long)]
    pub(crate) resume: bool,
    /// Steps between checkpoints.
    #[arg(long, default_value_t = 100)]
    pub(crate) checkpoint_every: usize,
    /// Threads rendering demonstrations.
    #[arg(long, default_value_t = 2)]
    pub(crate) threads: usize,
    /// Skip the closed-loop evaluation.
    #[arg(long)]
    pub(crate) no_eval: bool,
    /// Give the model TravelUAV's navigation aids (start-to-target bearing,
    /// position in the target frame, the assistant's landing notice) as a
    /// guidance token; `--guidance false` trains the instruction-and-views
    /// model alone.
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    pub(crate) guidance: bool,
}

/// The built-in batch limits (the paper's `R = 5`) for `model`: guidance
/// vectors when it has a guidance token.
pub(crate) fn batch_shape(model: &ForeFly) -> Result<BatchShape> {
    let guidance = match &model.guidance {
        None => None,
        Some(lin) if lin.weight.dims()[0] == GUIDANCE_DIMS => Some(GuidanceConfig {
            down_fov_deg: EnvConfig::default().camera.fov_deg,
        }),
        Some(lin) => bail!(
            "the model's guidance token reads {} values; this build gives {GUIDANCE_DIMS}",
            lin.weight.dims()[0]
        ),
    };
    Ok(BatchShape {
        recent: 5,
        max_instruction: 64,
        pad_id: 0,
        guidance,
    })
}

pub(crate) fn preset(name: &str) -> Result<ForeFlyConfig> {
    Ok(match name {
        "tiny" => ForeFlyConfig::tiny(),
        "small" => ForeFlyConfig::small(),
        other => bail!("unknown preset {other:?}: expected tiny or small (paper needs a GPU)"),
    })
}

/// The network `args` trains: the preset, with the guidance token when asked.
pub(crate) fn model_config(args: &Args) -> Result<ForeFlyConfig> {
    Ok(preset(&args.preset)?.with_guidance_dims(if args.guidance { GUIDANCE_DIMS } else { 0 }))
}

/// Devices: the plain one (features, flights) and its autodiff twin.
pub(crate) struct Devices {
    pub(crate) plain: Device,
    pub(crate) train: Device,
}

pub(crate) fn devices(name: &str) -> Result<Devices> {
    let choice: DeviceChoice = name.parse()?;
    let plain = choice.device()?;
    Ok(Devices {
        train: plain.clone().autodiff(),
        plain,
    })
}

/// What every variant of a run shares: demonstrations with cached features
/// and the frozen pretrained encoder.
pub(crate) struct Prepared {
    pub(crate) tokenizer: InstructionTokenizer,
    pub(crate) encoder: VisualEncoder,
    pub(crate) encoder_id: String,
    pub(crate) demos: Vec<Demo>,
    pub(crate) specs: Vec<EpisodeSpec>,
    pub(crate) timings: Vec<(String, f64)>,
}

/// Appends JSON lines to the run's log.
pub(crate) struct Log {
    file: std::io::BufWriter<std::fs::File>,
}

impl Log {
    pub(crate) fn open(path: &Path, keep: impl Fn(&Value) -> bool) -> Result<Self> {
        // On resume, drop the lines of steps the checkpoint does not hold.
        let old = std::fs::read_to_string(path).unwrap_or_default();
        let kept: Vec<&str> = old
            .lines()
            .filter(|l| serde_json::from_str::<Value>(l).is_ok_and(|v| keep(&v)))
            .collect();
        let mut file = std::io::BufWriter::new(
            std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?,
        );
        for l in kept {
            writeln!(file, "{l}")?;
        }
        Ok(Self { file })
    }

    pub(crate) fn write(&mut self, v: &Value) -> Result<()> {
        writeln!(self.file, "{v}")?;
        self.file.flush()?;
        Ok(())
    }
}

fn phase_rank(name: &str) -> usize {
    match name {
        "pretrain" => 0,
        "stage1" => 1,
        "stage2" => 2,
        other => other
            .strip_prefix("dagger")
            .and_then(|r| r.parse::<usize>().ok())
            .map_or(usize::MAX, |r| 2 + r),
    }
}

fn fnv(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// Demonstrations, the pretrained encoder and the feature cache, read from
/// `out` where an earlier (interrupted) run left them.
pub(crate) fn prepare(
    args: &Args,
    config: &ForeFlyConfig,
    dev: &Devices,
    out: &Path,
    log: &mut Log,
) -> Result<Prepared> {
    let mut timings = Vec::new();
    let tokenizer = InstructionTokenizer::builtin()?;
    let size = config.visual.image_size;
    let clock = Instant::now();
    let planner = forefly_sim::PlannerConfig::default();
    let specs: Vec<EpisodeSpec> = (0..args.episodes)
        .map(|k| {
            find_episode(Split::Seen, Purpose::Train, k, |s, m| {
                World::for_split(s, m, &planner).map(std::sync::Arc::new)
            })
            .map(|(_, spec)| spec)
        })
        .collect::<forefly_sim::Result<_>>()?;

    let enc_path = out.join("encoder.safetensors");
    let feat_dir = out.join("features");
    std::fs::create_dir_all(&feat_dir)?;
    let cached = enc_path.is_file()
        && specs
            .iter()
            .all(|s| feat_dir.join(format!("{}.json", s.id)).is_file());
    let sample_cfg = SampleConfig::default();
    let d = config.llm.d_model;
    if cached {
        let encoder = load_weights(config.visual.init(&dev.train)?, &enc_path)?.frozen();
        let encoder_id = format!("{:016x}", fnv(&std::fs::read(&enc_path)?));
        let demos = specs
            .iter()
            .map(|s| Demo::load(&feat_dir.join(&s.id), &encoder_id, d, &sample_cfg))
            .collect::<forefly_train::Result<Vec<_>>>()?;
        eprintln!(
            "reusing {} demonstrations and the encoder in {}",
            demos.len(),
            out.display()
        );
        timings.push(("cache".into(), clock.elapsed().as_secs_f64()));
        return Ok(Prepared {
            tokenizer,
            encoder,
            encoder_id,
            demos,
            specs,
            timings,
        });
    }

    let episodes = crate::gen_data::produce(
        &[Split::Seen],
        Purpose::Train,
        args.episodes,
        0,
        size,
        args.threads,
        |_, ep| Ok(ep),
    )?;
    timings.push(("data".into(), clock.elapsed().as_secs_f64()));
    eprintln!(
        "{} demonstrations ({} states) rendered in {:.1} s",
        episodes.len(),
        episodes.iter().map(|e| e.len()).sum::<usize>(),
        clock.elapsed().as_secs_f64()
    );

    let clock = Instant::now();
    dev.train.seed(args.seed ^ 0xe4c0);
    let encoder = config.visual.init(&dev.train)?;
    let frames: Vec<_> = episodes.iter().map(|e| &e.frames).collect();
    let cfg = PretrainConfig {
        steps: args.pretrain_steps,
        batch: 64,
        lr: 1e-3,
        classes: SemanticClass::COUNT,
        depth_weight: 4.0,
        seed: args.seed,
    };
    let bar = progress(cfg.steps, "pretrain ψ");
    let mut log_err = None;
    let encoder = pretrain_encoder(encoder, &frames, &cfg, &dev.train, |l| {
        bar.inc(1);
        bar.set_message(format!(
            "pretrain ψ semantic {:.3} depth {:.4}",
            l.semantic, l.depth
        ));
        if let Err(e) = log.write(&json!({
            "phase": "pretrain", "step": l.step, "semantic": l.semantic, "depth": l.depth
        })) {
            log_err.get_or_insert(e);
        }
    })?;
    bar.finish_and_clear();
    if let Some(e) = log_err {
        return Err(e);
    }
    let encoder = encoder.frozen();
    save_weights(&encoder, &enc_path)?;
    let encoder_id = format!("{:016x}", fnv(&std::fs::read(&enc_path)?));
    timings.push(("pretrain".into(), clock.elapsed().as_secs_f64()));
    eprintln!(
        "ψ pretrained in {:.1} s ({} steps)",
        clock.elapsed().as_secs_f64(),
        cfg.steps
    );

    let clock = Instant::now();
    let plain_encoder = encoder.valid();
    let bar = progress(episodes.len(), "encode ψ");
    let mut demos = Vec::with_capacity(episodes.len());
    for (ep, spec) in episodes.iter().zip(&specs) {
        let features = EpisodeFeatures::encode(&plain_encoder, &ep.frames, &dev.plain, 8)?;
        let tokens = tokenizer.encode(&ep.meta.instruction)?;
        let demo = Demo::expert(
            &ep.meta.id,
            tokens,
            &ep.meta.poses,
            ep.meta.target.position,
            features,
            &sample_cfg,
        )?;
        if demo.id != spec.id {
            bail!(
                "demonstration {} does not match episode {}",
                demo.id,
                spec.id
            );
        }
        demo.save(&feat_dir.join(&demo.id), &encoder_id)?;
        demos.push(demo);
        bar.inc(1);
    }
    bar.finish_and_clear();
    timings.push(("features".into(), clock.elapsed().as_secs_f64()));
    eprintln!("features cached in {:.1} s", clock.elapsed().as_secs_f64());
    Ok(Prepared {
        tokenizer,
        encoder,
        encoder_id,
        demos,
        specs,
        timings,
    })
}

/// The phases of a run, in order, and the config each trains.
fn phases(config: &ForeFlyConfig, dagger_rounds: usize) -> Vec<(String, ForeFlyConfig)> {
    let mut out = vec![
        (
            "stage1".to_string(),
            config.clone().with_head(HeadVariant::Mlp),
        ),
        ("stage2".to_string(), config.clone()),
    ];
    out.extend((1..=dagger_rounds).map(|r| (format!("dagger{r}"), config.clone())));
    out
}

fn stage_config(args: &Args, peak: f64, samples: usize, epochs: f64, seed: u64) -> StageConfig {
    let total = ((epochs * samples as f64) / args.batch.max(1) as f64)
        .ceil()
        .max(1.0) as usize;
    StageConfig {
        schedule: Schedule {
            peak,
            warmup: (total / 20).clamp(1, 100),
            total,
            min_ratio: 0.05,
        },
        batch: args.batch,
        grad_clip: 1.0,
        weight_decay: 0.01,
        seed,
    }
}

/// Where the model is saved before the DAgger rounds (for the comparison).
pub(crate) const NO_DAGGER_DIR: &str = "model-no-dagger";

/// Trains `config` through both stages and the DAgger rounds on `prep`,
/// resuming from the run's latest checkpoint when `args.resume`; saves the
/// result in `out/model` (and the model before DAgger in
/// `out/model-no-dagger`).
pub(crate) fn train_model(
    args: &Args,
    config: &ForeFlyConfig,
    prep: &Prepared,
    dev: &Devices,
    out: &Path,
    log: &mut Log,
) -> Result<ForeFly> {
    let ckpt_root = out.join("checkpoints");
    std::fs::create_dir_all(&ckpt_root)?;
    let mut resume: Option<(PathBuf, usize)> = None;
    if args.resume
        && let Some(dir) = latest_checkpoint(&ckpt_root)?
    {
        let p: Progress =
            serde_json::from_str(&std::fs::read_to_string(dir.join("progress.json"))?)?;
        eprintln!(
            "resuming from {} ({} step {})",
            dir.display(),
            p.phase,
            p.step
        );
        resume = Some((dir, phase_rank(&p.phase)));
    }
    let objective = Objective::paper();
    let sample_cfg = SampleConfig::default();
    let d = config.llm.d_model;
    let mut extra: Vec<Demo> = Vec::new();
    let mut model: Option<ForeFly> = None;
    for (i, (phase, phase_cfg)) in phases(config, args.dagger_rounds).iter().enumerate() {
        let rank = phase_rank(phase);
        let round = rank.saturating_sub(2);
        // Started before the interruption: its inputs are on disk.
        let replay = resume.as_ref().is_some_and(|(_, r)| rank <= *r);
        if round >= 1 {
            let dir = out.join("dagger").join(format!("round-{round}"));
            if replay {
                if !dir.join("done").is_file() {
                    bail!(
                        "{} is incomplete; cannot resume round {round}",
                        dir.display()
                    );
                }
                extra.extend(read_round(&dir, &prep.encoder_id, d, &sample_cfg)?);
            } else {
                let Some(m) = model.as_ref() else {
                    bail!("phase {phase} has no model to fly");
                };
                if round == 1 {
                    save_checkpoint(&out.join(NO_DAGGER_DIR), config, m)?;
                }
                extra.extend(dagger_round(args, prep, m, dev, &dir, round)?);
            }
        }
        if resume.as_ref().is_some_and(|(_, r)| rank < *r) {
            continue;
        }
        let union: Vec<Demo>;
        let demos: &[Demo] = if round >= 1 {
            union = prep.demos.iter().chain(&extra).cloned().collect();
            &union
        } else {
            &prep.demos
        };
        let set = TrainSet::from_demos(demos);
        let (epochs, peak) = match rank {
            1 => (args.epochs / 3.0, args.lr),
            2 => (args.epochs, args.lr),
            _ => (args.dagger_epochs, args.dagger_lr.unwrap_or(args.lr)),
        };
        let cfg = stage_config(
            args,
            peak,
            set.len(),
            epochs,
            args.seed ^ ((rank as u64) << 8),
        );
        let (mut m, mut optim, first) = match resume.take() {
            Some((dir, _)) => {
                let r = load_train_checkpoint(&dir, cfg.optimizer(), &dev.train)?;
                if r.progress.done {
                    model = Some(r.model);
                    continue;
                }
                (r.model, r.optim, r.progress.step)
            }
            None => (
                begin_phase(args, i, phase_cfg, model.take(), prep, dev)?,
                cfg.optimizer(),
                0,
            ),
        };
        let total = cfg.schedule.total;
        let bar = progress(total, phase);
        bar.set_position(first as u64);
        let clock = Instant::now();
        let mut log_err: Option<anyhow::Error> = None;
        let every = args.checkpoint_every.max(1);
        let shape = batch_shape(&m)?;
        m = run_stage(
            m,
            &set,
            shape,
            &objective,
            &cfg,
            &mut optim,
            first..total,
            &dev.train,
            |m, o, l: &StepLog| {
                bar.inc(1);
                let rate = (l.step + 1 - first) as f64 / clock.elapsed().as_secs_f64().max(1e-9);
                let terms: String = l
                    .terms
                    .iter()
                    .map(|(n, v)| format!(" {n} {v:.3}"))
                    .collect();
                bar.set_message(format!("{phase} loss {:.3}{terms}", l.loss));
                let mut entry = json!({"phase": phase, "step": l.step, "lr": l.lr,
                    "loss": l.loss, "steps_per_s": rate});
                for (n, v) in &l.terms {
                    entry[n.as_str()] = json!(v);
                }
                if let Err(e) = log.write(&entry) {
                    log_err.get_or_insert(e);
                }
                let done = l.step + 1 == total;
                if done || (l.step + 1).is_multiple_of(every) {
                    let progress = Progress {
                        phase: phase.clone(),
                        step: l.step + 1,
                        done,
                    };
                    save_train_checkpoint(&ckpt_root, phase_cfg, m, o, &progress)?;
                }
                Ok(())
            },
        )
        .map_err(|e| match e {
            forefly_train::TrainError::NonFiniteLoss { .. } => anyhow::anyhow!(
                "{e}; the last good checkpoint is in {}",
                ckpt_root.display()
            ),
            other => other.into(),
        })?;
        bar.finish_and_clear();
        if let Some(e) = log_err {
            return Err(e);
        }
        eprintln!(
            "{phase}: {} steps of {} samples in {:.1} s ({} samples in the set)",
            total - first,
            args.batch,
            clock.elapsed().as_secs_f64(),
            set.len()
        );
        model = Some(m);
    }
    let Some(model) = model else {
        bail!("no phase ran");
    };
    save_checkpoint(&out.join("model"), config, &model)?;
    Ok(model)
}

/// The model a phase starts from: stage 1 a fresh network with the frozen
/// pretrained encoder; stage 2 the stage-1 network with the configured head
/// in place of the MLP head; a DAgger round the model so far.
fn begin_phase(
    args: &Args,
    index: usize,
    cfg: &ForeFlyConfig,
    previous: Option<ForeFly>,
    prep: &Prepared,
    dev: &Devices,
) -> Result<ForeFly> {
    let seed = args.seed.wrapping_add(index as u64);
    match (index, previous) {
        (0, _) => {
            dev.train.seed(seed);
            let mut m = cfg.init(&dev.train)?;
            m.visual = prep.encoder.clone().frozen();
            Ok(m)
        }
        (1, Some(mut m)) => {
            let head = if cfg.proximal || cfg.route_critical {
                cfg.head
            } else {
                HeadVariant::Mlp
            };
            if head != HeadVariant::Mlp {
                dev.train.seed(seed);
                m.head = ActionHeadConfig::new(cfg.llm.d_model, head).init(&dev.train);
            }
            Ok(m)
        }
        (_, Some(m)) => Ok(m),
        (i, None) => bail!("phase {i} has no model to continue"),
    }
}

fn read_round(dir: &Path, encoder_id: &str, d: usize, cfg: &SampleConfig) -> Result<Vec<Demo>> {
    let mut stems: Vec<PathBuf> = std::fs::read_dir(dir)?
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    stems.sort();
    stems
        .iter()
        .map(|p| Ok(Demo::load(&p.with_extension(""), encoder_id, d, cfg)?))
        .collect()
}

/// Flies the model on training episodes and keeps the corrected states.
fn dagger_round(
    args: &Args,
    prep: &Prepared,
    model: &ForeFly,
    dev: &Devices,
    dir: &Path,
    round: usize,
) -> Result<Vec<Demo>> {
    let clock = Instant::now();
    let _ = std::fs::remove_dir_all(dir);
    std::fs::create_dir_all(dir)?;
    let n = args.dagger_episodes.min(prep.specs.len());
    // Each round flies another slice of the training episodes.
    let specs: Vec<EpisodeSpec> = (0..n)
        .map(|k| prep.specs[((round - 1) * n + k) % prep.specs.len()].clone())
        .collect();
    let valid = model.valid();
    let bar = progress(specs.len(), &format!("dagger{round} flights"));
    let rollouts = fly(
        &valid,
        &prep.tokenizer,
        &specs,
        EnvConfig::default(),
        batch_shape(&valid)?,
        &SampleConfig::default(),
        32,
        &dev.plain,
        |_| bar.inc(1),
    )?;
    bar.finish_and_clear();
    let mut env = SimEnv::new(EnvConfig {
        render: false,
        ..EnvConfig::default()
    })?;
    let mut demos = Vec::with_capacity(rollouts.len());
    let mut states = 0;
    for r in &rollouts {
        match corrected_demo(
            r,
            &mut env,
            &SampleConfig::default(),
            args.dagger_max_deviation,
        ) {
            Ok(demo) => {
                states += demo.samples.len();
                demo.save(&dir.join(&demo.id), &prep.encoder_id)?;
                demos.push(demo);
            }
            Err(e) => eprintln!("dagger{round}: {} skipped: {e}", r.spec.id),
        }
    }
    std::fs::write(dir.join("done"), b"")?;
    let mut eval = Evaluation::new(Protocol::default())?;
    for r in &rollouts {
        eval.add(&r.episode)?;
    }
    let sr = eval
        .report()
        .value(Group::Seen, Subset::Full, "sr")
        .unwrap_or(0.0);
    eprintln!(
        "dagger{round}: {} flights (SR {sr:.1} % on these training episodes), {states} corrected states, {:.1} s",
        rollouts.len(),
        clock.elapsed().as_secs_f64()
    );
    Ok(demos)
}

/// Evaluation episodes of `split` (the held-out stream of each split).
pub(crate) fn eval_specs(split: Split, n: usize) -> Result<Vec<EpisodeSpec>> {
    let planner = forefly_sim::PlannerConfig::default();
    let mut cache: std::collections::HashMap<u64, std::sync::Arc<World>> = Default::default();
    (0..n)
        .map(|k| {
            let (_, spec) = find_episode(split, Purpose::Eval, k, |s, m| {
                if let Some(w) = cache.get(&m) {
                    return Ok(std::sync::Arc::clone(w));
                }
                let w = std::sync::Arc::new(World::for_split(s, m, &planner)?);
                cache.insert(m, std::sync::Arc::clone(&w));
                Ok(w)
            })?;
            Ok(spec)
        })
        .collect()
}

/// Flies `model` on `n` evaluation episodes of every split.
pub(crate) fn eval_model(
    model: &ForeFly,
    tokenizer: &InstructionTokenizer,
    splits: &[Split],
    n: usize,
    device: &Device,
    name: &str,
) -> Result<Vec<Episode>> {
    let mut specs = Vec::new();
    for &s in splits {
        specs.extend(eval_specs(s, n)?);
    }
    let bar = progress(specs.len(), name);
    let rollouts = fly(
        model,
        tokenizer,
        &specs,
        EnvConfig::default(),
        batch_shape(model)?,
        &SampleConfig::default(),
        32,
        device,
        |_| bar.inc(1),
    )?;
    bar.finish_and_clear();
    Ok(rollouts.into_iter().map(|r| r.episode).collect())
}

/// The episodes of a blind baseline.
pub(crate) fn eval_baseline(
    name: &str,
    splits: &[Split],
    n: usize,
    seed: u64,
) -> Result<Vec<Episode>> {
    let mut config = EnvConfig::default();
    let mut policy = baseline(name, seed, &config)?;
    config.render = policy.needs_views();
    let mut env = SimEnv::new(config)?;
    let mut out = Vec::new();
    for &s in splits {
        for spec in eval_specs(s, n)? {
            out.push(
                forefly_sim::rollout(&mut env, policy.as_mut(), &spec)
                    .with_context(|| format!("episode {}", spec.id))?,
            );
        }
    }
    Ok(out)
}

/// Writes `DIR/episodes/<policy>-<split>.jsonl` and returns the report.
pub(crate) fn write_episodes(out: &Path, policy: &str, episodes: &[Episode]) -> Result<Report> {
    let dir = out.join("episodes");
    std::fs::create_dir_all(&dir)?;
    let mut eval = Evaluation::new(Protocol::default())?;
    for split in Split::ALL {
        let path = dir.join(format!("{policy}-{}.jsonl", split.as_str()));
        let mut w = std::io::BufWriter::new(std::fs::File::create(&path)?);
        for e in episodes.iter().filter(|e| e.split == split) {
            writeln!(w, "{}", forefly_metrics::episode_to_json(e))?;
            eval.add(e)?;
        }
        w.flush()?;
    }
    Ok(eval.report())
}

/// Rows `| policy | group | n | NE | SR | OSR | SPL |` of the Full subsets.
pub(crate) fn table(rows: &[(&str, &Report)]) -> String {
    let mut s = String::from(
        "| Policy | Split | n | NE↓ (m) | SR↑ (%) | OSR↑ (%) | SPL↑ (%) |\n|---|---|---:|---:|---:|---:|---:|\n",
    );
    for (name, report) in rows {
        for g in [
            Group::Seen,
            Group::UnseenMap,
            Group::UnseenObject,
            Group::Unseen,
        ] {
            let cell = report.get(g, Subset::Full);
            let v = |k: &str| {
                report
                    .value(g, Subset::Full, k)
                    .map_or("–".to_string(), |x| format!("{x:.2}"))
            };
            s.push_str(&format!(
                "| {name} | {} | {} | {} | {} | {} | {} |\n",
                g.as_str(),
                cell.n,
                v("ne"),
                v("sr"),
                v("osr"),
                v("spl")
            ));
        }
    }
    s
}

fn default_out(args: &Args) -> PathBuf {
    PathBuf::from("runs").join(format!("train-{}-s{}", args.preset, args.seed))
}

/// DejaVu Sans (its licence is in `xtask/assets/DejaVuSans-LICENSE`), the
/// font of the plots' text: plotters' bitmap backend draws no text without one.
static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// Registers [`FONT`] as plotters' `sans-serif` (idempotent).
pub(crate) fn register_font() -> Result<()> {
    plotters::style::register_font("sans-serif", plotters::style::FontStyle::Normal, FONT)
        .map_err(|_| anyhow::anyhow!("the bundled font does not load"))
}

/// A loss curve per phase, against the run's global step.
pub(crate) fn plot_losses(log: &Path, png: &Path) -> Result<()> {
    use plotters::prelude::*;
    register_font()?;
    let text = std::fs::read_to_string(log)?;
    let mut series: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    let mut x = 0.0;
    for v in text
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
    {
        let (Some(phase), Some(loss)) = (v["phase"].as_str(), v["loss"].as_f64()) else {
            continue;
        };
        if series.last().is_none_or(|(p, _)| p != phase) {
            series.push((phase.to_string(), Vec::new()));
        }
        if let Some((_, pts)) = series.last_mut() {
            pts.push((x, loss));
        }
        x += 1.0;
    }
    let ymax = series
        .iter()
        .flat_map(|(_, p)| p.iter().map(|q| q.1))
        .fold(1e-3, f64::max);
    let (w, h) = (900u32, 500u32);
    let mut buf = vec![255u8; (3 * w * h) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        let draw = || -> std::result::Result<(), Box<dyn std::error::Error>> {
            let mut chart = ChartBuilder::on(&root)
                .margin(20)
                .x_label_area_size(40)
                .y_label_area_size(60)
                .build_cartesian_2d(0.0..x.max(1.0), 0.0..ymax * 1.05)?;
            chart
                .configure_mesh()
                .x_desc("step (all phases)")
                .y_desc("L = L_W + L_A")
                .draw()?;
            let colours = [BLUE, RED, GREEN, MAGENTA, CYAN, BLACK];
            for (k, (name, pts)) in series.iter().enumerate() {
                let c = colours[k % colours.len()];
                chart
                    .draw_series(LineSeries::new(pts.iter().copied(), c))?
                    .label(name.clone())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c));
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()?;
            root.present()?;
            Ok(())
        };
        draw().map_err(|e| anyhow::anyhow!("drawing {}: {e}", png.display()))?;
    }
    forefly_sim::write_rgb_png(png, w as usize, h as usize, &buf)?;
    Ok(())
}

pub(crate) fn run(args: &Args) -> Result<()> {
    let started = Instant::now();
    let config = model_config(args)?;
    let dev = devices(&args.device)?;
    let out = args.out.clone().unwrap_or_else(|| default_out(args));
    let ckpt = out.join("checkpoints").join(forefly_train::LATEST_FILE);
    if !args.resume && ckpt.is_file() {
        bail!(
            "{} holds a run already: pass --resume to continue it, or another --out",
            out.display()
        );
    }
    std::fs::create_dir_all(&out)?;
    eprintln!(
        "run folder {} (resume with: cargo xtask train --resume --out {} ...same options)",
        out.display(),
        out.display()
    );
    let log_path = out.join("train.jsonl");
    let resume_point = if args.resume {
        match latest_checkpoint(&out.join("checkpoints"))? {
            Some(dir) => {
                let p: Progress =
                    serde_json::from_str(&std::fs::read_to_string(dir.join("progress.json"))?)?;
                Some(p)
            }
            None => None,
        }
    } else {
        None
    };
    // On resume, keep the log lines the checkpoint holds (and the
    // pretraining's, when its encoder is reused).
    let encoder_kept = out.join("encoder.safetensors").is_file();
    let mut log = Log::open(&log_path, |v| match &resume_point {
        None => false,
        Some(p) => {
            let phase = v["phase"].as_str().unwrap_or("");
            let step = v["step"].as_u64().unwrap_or(u64::MAX) as usize;
            (phase == "pretrain" && encoder_kept)
                || (phase != "pretrain" && phase_rank(phase) < phase_rank(&p.phase))
                || (phase == p.phase && step < p.step)
        }
    })?;
    let prep = prepare(args, &config, &dev, &out, &mut log)?;
    let mut timings = prep.timings.clone();
    let clock = Instant::now();
    let model = train_model(args, &config, &prep, &dev, &out, &mut log)?;
    timings.push(("train".into(), clock.elapsed().as_secs_f64()));
    plot_losses(&log_path, &out.join("loss.png"))?;
    eprintln!(
        "wrote {} and {}",
        log_path.display(),
        out.join("loss.png").display()
    );
    if args.no_eval {
        return Ok(());
    }
    let clock = Instant::now();
    let splits = Split::ALL;
    let n = args.eval_episodes;
    let forefly = eval_model(
        &model.valid(),
        &prep.tokenizer,
        &splits,
        n,
        &dev.plain,
        "eval forefly",
    )?;
    let mut results = serde_json::Map::new();
    let mut reports: Vec<(String, Report)> = Vec::new();
    reports.push(("forefly".into(), write_episodes(&out, "forefly", &forefly)?));
    if args.dagger_rounds > 0 {
        let (_, b) = forefly_model::load_checkpoint(&out.join(NO_DAGGER_DIR), &dev.plain)?;
        let eps = eval_model(
            &b,
            &prep.tokenizer,
            &splits,
            n,
            &dev.plain,
            "eval forefly-no-dagger",
        )?;
        reports.push((
            "forefly-no-dagger".into(),
            write_episodes(&out, "forefly-no-dagger", &eps)?,
        ));
    }
    for name in ["random", "fixed"] {
        let eps = eval_baseline(name, &splits, n, args.seed)?;
        reports.push((name.into(), write_episodes(&out, name, &eps)?));
    }
    timings.push(("eval".into(), clock.elapsed().as_secs_f64()));
    for (name, r) in &reports {
        results.insert(name.replace('-', "_"), r.to_json());
    }
    let total = started.elapsed().as_secs_f64();
    timings.push(("total".into(), total));
    results.insert(
        "run".into(),
        json!({
            "preset": args.preset, "episodes": args.episodes, "eval_episodes": n,
            "epochs": args.epochs, "batch": args.batch, "lr": args.lr,
            "pretrain_steps": args.pretrain_steps, "dagger_rounds": args.dagger_rounds,
            "dagger_episodes": args.dagger_episodes, "dagger_epochs": args.dagger_epochs,
            "dagger_lr": args.dagger_lr.unwrap_or(args.lr),
            "dagger_max_deviation_m": args.dagger_max_deviation,
            "device": args.device, "seed": args.seed, "guidance": args.guidance,
            "timings_s": timings.iter().map(|(k, v)| (k.clone(), json!(v))).collect::<serde_json::Map<_, _>>(),
        }),
    );
    let path = out.join("results.json");
    forefly_model::write_atomic(
        &path,
        serde_json::to_string_pretty(&Value::Object(results))?.as_bytes(),
    )?;
    let rows: Vec<(&str, &Report)> = reports.iter().map(|(n, r)| (n.as_str(), r)).collect();
    eprintln!("wrote {} ({total:.0} s in all)", path.display());
    print!("{}", table(&rows));
    Ok(())
}
