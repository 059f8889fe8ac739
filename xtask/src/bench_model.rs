//! `cargo xtask bench-model`: forward and train-step (forward + L_W + L_A +
//! backward + AdamW with clipping) throughput of the ForeFly presets on the
//! CPU backends, beside the same architecture in PyTorch
//! (`scripts/bench_model_torch.py`) measured in the same run, printed as
//! ratios. The visual encoder is frozen, so its features are inputs here, as
//! a training loop caches them.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use burn::module::Module;
use burn::optim::grad_clipping::GradientClippingConfig;
use burn::optim::{AdamWConfig, GradientsParams};
use burn::tensor::{Device, Distribution, Int, Tensor, TensorData};
use forefly_losses::{LossBatch, Objective};
use forefly_model::{DeviceChoice, DeviceSpec, ForeFly, ForeFlyConfig, ForeFlyInput, Preset};

use crate::cli::cpu_seconds;

#[derive(clap::Args, Debug)]
#[command(allow_negative_numbers = true)]
pub(crate) struct Args {
    /// Presets, comma-separated (tiny, small).
    #[arg(long, default_value = "tiny,small")]
    presets: String,
    /// Backends, comma-separated (flex, ndarray, wgpu).
    #[arg(long, default_value = "flex,ndarray")]
    devices: String,
    /// Samples per batch (by default `cargo xtask train`'s, 16).
    #[arg(long, default_value_t = forefly_train::RunConfig::default().batch)]
    batch: usize,
    /// Seconds per measurement (after one warm-up call).
    #[arg(long, default_value_t = 3.0)]
    seconds: f64,
    /// Python with torch for the reference; `none` skips it.
    #[arg(long, default_value = "python3")]
    python: String,
    /// Threads PyTorch may use (the CI machine has 2 cores).
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Replicas for burn: each batch split in this many equal parts, each
    /// run on its own thread by a replica of the model, the gradients summed
    /// (burn's `GradientsAccumulator`) before one optimizer step (by default
    /// `cargo xtask train`'s, 2: both cores of a 2-core CPU; 1 measures
    /// burn's single-replica step, whose elementwise ops run on one thread).
    #[arg(long, default_value_t = forefly_train::RunConfig::default().replicas)]
    replicas: usize,
    /// Devices the replicas run on instead of each of --devices in turn
    /// (replica k on the k-th, cycling; the first is the main device, where
    /// the gradients are summed): `flex,ndarray` measures the gradient
    /// gather between two distinct devices.
    #[arg(long, value_delimiter = ',')]
    spread: Vec<DeviceSpec>,
}

/// A throughput, the cores it kept busy and, for train steps with replicas,
/// the time of the gradient gather.
#[derive(Debug, Clone, Copy)]
struct Rate {
    /// Calls per second.
    per_s: f64,
    /// Process CPU time over wall time while measuring (`NaN` if unknown).
    cores: f64,
}

/// Calls `f` once, then as often as fits in `seconds` (at least 3 times).
fn rate(seconds: f64, mut f: impl FnMut()) -> Rate {
    f();
    let cpu0 = cpu_seconds();
    let start = Instant::now();
    let mut n = 0u32;
    loop {
        f();
        n += 1;
        let el = start.elapsed().as_secs_f64();
        if el >= seconds && n >= 3 {
            let cores = match (cpu0, cpu_seconds()) {
                (Some(a), Some(b)) => (b - a) / el,
                _ => f64::NAN,
            };
            return Rate {
                per_s: f64::from(n) / el,
                cores,
            };
        }
    }
}

/// A CPU-sized preset by name (`paper` is refused: it does not fit).
fn preset(name: &str) -> Result<ForeFlyConfig> {
    let p: Preset = name.parse()?;
    if !p.fits_a_cpu() {
        bail!("preset {p} does not fit a CPU benchmark (tiny, small)");
    }
    Ok(p.config())
}

/// The batch of `scripts/bench_model_torch.py`: 24 instruction tokens (the
/// last 4 padding), 16 trajectory slots (half padding), 85 view tokens, a
/// recent memory of 4 frames and 6 route tokens.
fn input(cfg: &ForeFlyConfig, b: usize, device: &Device) -> ForeFlyInput {
    let d = cfg.llm.d_model;
    let (instr, k, recent, route) = (24, cfg.trajectory_points, 4 * 17, 6);
    let mask = |f: &dyn Fn(usize) -> bool, total: usize| {
        let v: Vec<bool> = (0..b * total).map(|i| f(i % total)).collect();
        forefly_model::mask(&v, [b, total], device)
    };
    let ids: Vec<i64> = (0..b * instr)
        .map(|i| 1 + (i * 7919 % (cfg.llm.vocab_size - 1)) as i64)
        .collect();
    let normal =
        |dims: [usize; 3]| Tensor::<3>::random(dims, Distribution::Normal(0.0, 1.0), device);
    ForeFlyInput {
        instruction: Tensor::<2, Int>::from_data(TensorData::new(ids, [b, instr]), device),
        instruction_pad: mask(&|j| j >= instr - 4, instr),
        trajectory: normal([b, k, 3]),
        trajectory_pad: mask(&|j| j < k / 2, k),
        views: normal([b, 85, d]),
        recent: normal([b, recent, d]),
        recent_pad: mask(&|_| false, recent),
        route: normal([b, route, d]),
        route_pad: mask(&|_| false, route),
        guidance: (cfg.guidance_dims > 0).then(|| {
            Tensor::<2>::random(
                [b, cfg.guidance_dims],
                Distribution::Normal(0.0, 1.0),
                device,
            )
        }),
    }
}

/// One replica's share of a batch: inputs and targets.
struct Chunk {
    x: ForeFlyInput,
    target_p: Tensor<3>,
    target_c: Tensor<3>,
    target_dir: Tensor<2>,
    target_mag: Tensor<1>,
}

impl Chunk {
    fn new(cfg: &ForeFlyConfig, b: usize, device: &Device) -> Self {
        let (n, d) = (cfg.n_foresight, cfg.llm.d_model);
        let normal =
            |dims: [usize; 3]| Tensor::<3>::random(dims, Distribution::Normal(0.0, 1.0), device);
        let dir = Tensor::<2>::random([b, 3], Distribution::Normal(0.0, 1.0), device);
        Self {
            x: input(cfg, b, device),
            target_p: normal([b, n, d]),
            target_c: normal([b, n, d]),
            target_dir: dir.clone() / dir.square().sum_dim(1).sqrt(),
            target_mag: Tensor::<1>::random([b], Distribution::Uniform(0.0, 1.0), device),
        }
    }

    /// Forward, `weight * (L_W + L_A)`, backward: the gradients of `model`.
    fn grads(&self, model: &ForeFly, weight: f32) -> GradientsParams {
        let out = model.forward(self.x.clone());
        let b = self.target_mag.dims()[0];
        let batch = LossBatch {
            z_proximal: out.z_proximal,
            target_proximal: self.target_p.clone(),
            z_route: out.z_route,
            target_route: self.target_c.clone(),
            has_targets: Tensor::ones([b], &self.target_mag.device()),
            direction: out.action.direction,
            target_direction: self.target_dir.clone(),
            magnitude: out.action.magnitude,
            target_magnitude: self.target_mag.clone(),
        };
        let (loss, _) = Objective::paper().forward(&batch);
        GradientsParams::from_grads((loss * weight).backward(), model)
    }
}

/// Forward passes and train steps per second with `args.replicas` threads
/// sharing each batch, replica `k` on `spread[k % len]` (the first is the
/// main device), and the mean replica scatter and gradient gather per step,
/// milliseconds (`NaN` with one replica).
fn measure(
    cfg: &ForeFlyConfig,
    spread: &[DeviceSpec],
    args: &Args,
) -> Result<(Rate, Rate, [f64; 2])> {
    let plain: Vec<Device> = spread
        .iter()
        .map(|s| s.device())
        .collect::<Result<_, _>>()?;
    let device = plain.first().context("no device")?.clone();
    device.seed(0);
    let r = args.replicas.max(1);
    if !args.batch.is_multiple_of(r) {
        bail!("--batch {} is not a multiple of --replicas {r}", args.batch);
    }
    let b = args.batch / r;
    let on = |k: usize| &plain[k % plain.len()];
    let model = cfg.init(&device)?;
    let xs: Vec<(ForeFlyInput, ForeFly)> = (0..r)
        .map(|k| (input(cfg, b, on(k)), model.clone().to_device(on(k))))
        .collect();
    let forward = rate(args.seconds, || {
        std::thread::scope(|scope| {
            for (x, m) in &xs {
                scope.spawn(move || {
                    let out = m.forward(x.clone());
                    let _: f32 = out.action.magnitude.sum().into_scalar();
                });
            }
        });
    });

    let ad: Vec<Device> = plain.iter().map(|d| d.clone().autodiff()).collect();
    let model = cfg.init(&ad[0])?;
    let chunks: Vec<Chunk> = (0..r)
        .map(|k| Chunk::new(cfg, b, &ad[k % ad.len()]))
        .collect();
    let mut optim = AdamWConfig::new()
        .with_weight_decay(0.01)
        .with_grad_clipping(Some(GradientClippingConfig::Norm(1.0)))
        .init();
    let weight = 1.0 / r as f32;
    let mut slot = Some(model);
    let (mut scatter_s, mut gather_s, mut steps) = (0.0, 0.0, 0u32);
    let mut failed = None;
    let train = rate(args.seconds, || {
        let m = slot.take().expect("model is put back after every step");
        let grads = if r == 1 {
            chunks[0].grads(&m, 1.0)
        } else {
            match forefly_train::parallel_grads(&m, &ad, r, |k, replica, _| {
                ((), chunks[k].grads(replica, weight))
            }) {
                Ok(step) => {
                    scatter_s += step.scatter_s;
                    gather_s += step.gather_s;
                    steps += 1;
                    step.grads
                }
                Err(e) => {
                    failed.get_or_insert(e);
                    GradientsParams::new()
                }
            }
        };
        slot = Some(optim.step(1e-4, m, grads));
    });
    if let Some(e) = failed {
        return Err(e.into());
    }
    drop(slot.context("model lost")?);
    let ms = |s: f64| {
        if steps == 0 {
            f64::NAN
        } else {
            1e3 * s / f64::from(steps)
        }
    };
    Ok((forward, train, [ms(scatter_s), ms(gather_s)]))
}

/// The PyTorch figures, or why there are none.
fn torch(args: &Args, preset: &str) -> std::result::Result<(Rate, Rate, String), String> {
    if args.python == "none" {
        return Err("skipped (--python none)".into());
    }
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scripts/bench_model_torch.py");
    let out = std::process::Command::new(&args.python)
        .arg(&script)
        .args(["--preset", preset])
        .args(["--batch", &args.batch.to_string()])
        .args(["--threads", &args.threads.to_string()])
        .args(["--seconds", &args.seconds.to_string()])
        .output()
        .map_err(|e| format!("{}: {e}", args.python))?;
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        let last = err.lines().last().unwrap_or("").to_string();
        return Err(format!("not available ({last})"));
    }
    let v: serde_json::Value =
        serde_json::from_slice(&out.stdout).map_err(|e| format!("bad output: {e}"))?;
    let num = |k: &str| v.get(k).and_then(serde_json::Value::as_f64);
    let cores = |k: &str| num(k).unwrap_or(f64::NAN);
    match (num("forward_per_s"), num("train_steps_per_s")) {
        (Some(f), Some(t)) => Ok((
            Rate {
                per_s: f,
                cores: cores("forward_cores"),
            },
            Rate {
                per_s: t,
                cores: cores("train_cores"),
            },
            v["torch"].as_str().unwrap_or("?").to_string(),
        )),
        _ => Err("output lacks forward_per_s / train_steps_per_s".into()),
    }
}

pub(crate) fn run(args: &Args) -> Result<()> {
    let rows: Vec<Vec<DeviceSpec>> = if args.spread.is_empty() {
        args.devices
            .split(',')
            .map(|s| {
                let choice: DeviceChoice =
                    s.trim().parse().with_context(|| format!("--devices {s}"))?;
                Ok(vec![choice.into()])
            })
            .collect::<Result<_>>()?
    } else {
        vec![args.spread.clone()]
    };
    println!(
        "| preset | backend | forward batches/s | train steps/s | forward vs PyTorch | train vs PyTorch | cores busy (forward / train) | replicas / gradients ms per step |"
    );
    println!("|---|---|---:|---:|---:|---:|---:|---:|");
    let mut notes = Vec::new();
    for name in args.presets.split(',').map(str::trim) {
        let cfg = preset(name)?;
        eprintln!("{name}: PyTorch reference ...");
        let reference = torch(args, name);
        match &reference {
            Ok((f, t, version)) => {
                println!(
                    "| {name} | PyTorch {version} CPU, {} threads | {:.2} | {:.2} | 1.00 | 1.00 | {:.2} / {:.2} | - |",
                    args.threads, f.per_s, t.per_s, f.cores, t.cores
                );
            }
            Err(why) => notes.push(format!("{name}: PyTorch {why}")),
        }
        for spread in &rows {
            let label: Vec<String> = spread.iter().map(ToString::to_string).collect();
            let label = label.join(",");
            eprintln!("{name}: {label} ...");
            let (f, t, [scatter_ms, gather_ms]) = measure(&cfg, spread, args)?;
            let ratio =
                |x: f64, r: Option<f64>| r.map_or("-".to_string(), |r| format!("{:.2}", x / r));
            let replicas = match args.replicas {
                0 | 1 => String::new(),
                n => format!(", {n} replicas"),
            };
            let gather = if gather_ms.is_nan() {
                "-".to_string()
            } else {
                format!("{scatter_ms:.2} / {gather_ms:.2}")
            };
            println!(
                "| {name} | {label}{replicas} | {:.2} | {:.2} | {} | {} | {:.2} / {:.2} | {gather} |",
                f.per_s,
                t.per_s,
                ratio(f.per_s, reference.as_ref().ok().map(|r| r.0.per_s)),
                ratio(t.per_s, reference.as_ref().ok().map(|r| r.1.per_s)),
                f.cores,
                t.cores,
            );
        }
    }
    println!();
    println!(
        "batch {} ({} per replica), {} s per figure, same run; cores busy = process CPU time / wall time",
        args.batch,
        args.batch / args.replicas.max(1),
        args.seconds
    );
    for n in notes {
        println!("{n}");
    }
    Ok(())
}
