//! `cargo xtask bench-model`: forward and train-step (forward + L_W + L_A +
//! backward + AdamW with clipping) throughput of the ForeFly presets on the
//! CPU backends, beside the same architecture in PyTorch
//! (`scripts/bench_model_torch.py`) measured in the same run, printed as
//! ratios. The visual encoder is frozen, so its features are inputs here, as
//! a training loop caches them.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use burn::optim::grad_clipping::GradientClippingConfig;
use burn::optim::{AdamWConfig, GradientsParams};
use burn::tensor::{Device, Distribution, Int, Tensor, TensorData};
use forefly_losses::{LossBatch, Objective};
use forefly_model::{DeviceChoice, ForeFlyConfig, ForeFlyInput, Preset};

#[derive(clap::Args, Debug)]
#[command(allow_negative_numbers = true)]
pub(crate) struct Args {
    /// Presets, comma-separated (tiny, small).
    #[arg(long, default_value = "tiny,small")]
    presets: String,
    /// Backends, comma-separated (flex, ndarray, wgpu).
    #[arg(long, default_value = "flex,ndarray")]
    devices: String,
    /// Samples per batch.
    #[arg(long, default_value_t = 8)]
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
}

/// Calls `f` once, then as often as fits in `seconds` (at least 3 times);
/// calls per second.
fn rate(seconds: f64, mut f: impl FnMut()) -> f64 {
    f();
    let start = Instant::now();
    let mut n = 0u32;
    loop {
        f();
        n += 1;
        let el = start.elapsed().as_secs_f64();
        if el >= seconds && n >= 3 {
            return f64::from(n) / el;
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

/// Forward passes per second and train steps per second on `device`.
fn measure(cfg: &ForeFlyConfig, choice: DeviceChoice, args: &Args) -> Result<(f64, f64)> {
    let device = choice.device()?;
    device.seed(0);
    let b = args.batch;
    let model = cfg.init(&device)?;
    let x = input(cfg, b, &device);
    let forward = rate(args.seconds, || {
        let out = model.forward(x.clone());
        let _: f32 = out.action.magnitude.sum().into_scalar();
    });

    let ad = device.autodiff();
    let mut model = cfg.init(&ad)?;
    let x = input(cfg, b, &ad);
    let (n, d) = (cfg.n_foresight, cfg.llm.d_model);
    let normal = |dims: [usize; 3]| Tensor::<3>::random(dims, Distribution::Normal(0.0, 1.0), &ad);
    let target_p = normal([b, n, d]);
    let target_c = normal([b, n, d]);
    let dir = Tensor::<2>::random([b, 3], Distribution::Normal(0.0, 1.0), &ad);
    let target_dir = dir.clone() / dir.square().sum_dim(1).sqrt();
    let target_mag = Tensor::<1>::random([b], Distribution::Uniform(0.0, 1.0), &ad);
    let objective = Objective::paper();
    let mut optim = AdamWConfig::new()
        .with_weight_decay(0.01)
        .with_grad_clipping(Some(GradientClippingConfig::Norm(1.0)))
        .init();
    let mut slot = Some(model);
    let train = rate(args.seconds, || {
        let m = slot.take().expect("model is put back after every step");
        let out = m.forward(x.clone());
        let batch = LossBatch {
            z_proximal: out.z_proximal,
            target_proximal: target_p.clone(),
            z_route: out.z_route,
            target_route: target_c.clone(),
            has_targets: Tensor::ones([b], &ad),
            direction: out.action.direction,
            target_direction: target_dir.clone(),
            magnitude: out.action.magnitude,
            target_magnitude: target_mag.clone(),
        };
        let (loss, _) = objective.forward(&batch);
        let grads = GradientsParams::from_grads(loss.backward(), &m);
        slot = Some(optim.step(1e-4, m, grads));
    });
    model = slot.context("model lost")?;
    drop(model);
    Ok((forward, train))
}

/// The PyTorch figures, or why there are none.
fn torch(args: &Args, preset: &str) -> std::result::Result<(f64, f64, String), String> {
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
    match (num("forward_per_s"), num("train_steps_per_s")) {
        (Some(f), Some(t)) => Ok((f, t, v["torch"].as_str().unwrap_or("?").to_string())),
        _ => Err("output lacks forward_per_s / train_steps_per_s".into()),
    }
}

pub(crate) fn run(args: &Args) -> Result<()> {
    let devices: Vec<DeviceChoice> = args
        .devices
        .split(',')
        .map(|s| s.trim().parse().with_context(|| format!("--devices {s}")))
        .collect::<Result<_>>()?;
    println!(
        "| preset | backend | forward batches/s | train steps/s | forward vs PyTorch | train vs PyTorch |"
    );
    println!("|---|---|---|---|---|---|");
    let mut notes = Vec::new();
    for name in args.presets.split(',').map(str::trim) {
        let cfg = preset(name)?;
        eprintln!("{name}: PyTorch reference ...");
        let reference = torch(args, name);
        match &reference {
            Ok((f, t, version)) => {
                println!(
                    "| {name} | PyTorch {version} CPU, {} threads | {f:.2} | {t:.2} | 1.00 | 1.00 |",
                    args.threads
                );
            }
            Err(why) => notes.push(format!("{name}: PyTorch {why}")),
        }
        for &choice in &devices {
            eprintln!("{name}: {choice} ...");
            let (f, t) = measure(&cfg, choice, args)?;
            let ratio =
                |x: f64, r: Option<f64>| r.map_or("-".to_string(), |r| format!("{:.2}", x / r));
            println!(
                "| {name} | {choice} | {f:.2} | {t:.2} | {} | {} |",
                ratio(f, reference.as_ref().ok().map(|r| r.0)),
                ratio(t, reference.as_ref().ok().map(|r| r.1)),
            );
        }
    }
    println!();
    println!(
        "batch {}, {} s per figure, same run",
        args.batch, args.seconds
    );
    for n in notes {
        println!("{n}");
    }
    Ok(())
}
