//! `cargo xtask bench-model`: forward and train-step (forward + L_W + L_A +
//! backward + AdamW with clipping) throughput of the ForeFly presets on the
//! CPU backends, beside the same architecture in PyTorch
//! (`scripts/bench_model_torch.py`) measured in the same run, printed as
//! ratios. The visual encoder is frozen, so its features are inputs here, as
//! a training loop caches them.

use std::time::Instant;

use anyhow::{Context, Result, bail};
use burn::module::Module;
use burn::optim::grad_clipping::GradientClippingConfig;
use burn::optim::{AdamWConfig, GradientsParams};
use burn::tensor::Device;
use forefly_model::{DeviceChoice, DeviceSpec, ForeFly, ForeFlyConfig, ForeFlyInput, Preset};

use crate::cli::cpu_seconds;

mod batch;
mod flops;
mod machine;
mod torch;

use batch::{Chunk, input};
use flops::BenchShape;
use torch::{Figure as Rate, median, ratio_cell};

#[derive(clap::Args, Debug)]
#[command(allow_negative_numbers = true)]
pub(crate) struct Args {
    /// Presets, comma-separated (tiny, small).
    #[arg(long, default_value = "tiny,small")]
    presets: String,
    /// Devices, comma-separated, one row each with every replica on it:
    /// flex; ndarray and `wgpu[:N]` with their features; `ws://HOST:PORT`, a
    /// `serve` worker (the `remote` feature), whose row shows what moving
    /// the parameters there and the gradients back costs a step.
    #[arg(long, default_value = "flex")]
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
    /// One more row, after --devices' rows, whose replicas share these
    /// devices (replica k on the k-th, cycling; the first local one is the
    /// main device, where the gradients are summed, flex when all are
    /// workers'): `flex,ndarray` measures the gradient gather between two
    /// distinct devices, `flex,ws://HOST:PORT` a local replica beside one on
    /// a `serve` worker.
    #[arg(long, value_delimiter = ',')]
    spread: Vec<DeviceSpec>,
    /// Rounds per preset, PyTorch and burn measured alternately in each, so
    /// that the machine's drift over a run reaches both alike: rates are the
    /// rounds' medians, ratios the median of the rounds' own ratios.
    #[arg(long, default_value_t = 3)]
    rounds: usize,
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

/// Forward passes and train steps per second with `args.replicas` threads
/// sharing each batch, replica `k` on `spread[k % len]` (the first is the
/// main device), and the mean replica scatter, gradient gather (`NaN` with
/// one replica) and optimizer step per train step, milliseconds: the
/// serial parts of a step, which leave the other cores idle.
fn measure(
    cfg: &ForeFlyConfig,
    spread: &[DeviceSpec],
    args: &Args,
) -> Result<(Rate, Rate, [f64; 3])> {
    let plain: Vec<Device> = spread
        .iter()
        .map(|s| s.device())
        .collect::<Result<_, _>>()?;
    // The main device as a run has it: the first local one, flex when every
    // listed device is a worker's (`ws://...`).
    let device = match spread.iter().position(|s| !s.is_remote()) {
        Some(i) => plain[i].clone(),
        None if plain.is_empty() => bail!("no device"),
        None => DeviceChoice::Flex.device()?,
    };
    device.seed(0);
    let r = args.replicas.max(1);
    if !args.batch.is_multiple_of(r) {
        bail!("--batch {} is not a multiple of --replicas {r}", args.batch);
    }
    let b = args.batch / r;
    let tokens = BenchShape::DEFAULT.tokens();
    let on = |k: usize| &plain[k % plain.len()];
    let model = cfg.init(&device)?;
    let xs: Vec<(ForeFlyInput, ForeFly)> = (0..r)
        .map(|k| (input(cfg, b, tokens, on(k)), model.clone().to_device(on(k))))
        .collect();
    // Each replica's forward on a rayon pool of its own, as the closed-loop
    // forward runs its parts (and the training its replicas).
    let pools = forefly_train::thread_pools(r)?;
    let forward = rate(args.seconds, || {
        std::thread::scope(|scope| {
            for ((x, m), pool) in xs.iter().zip(pools.iter()) {
                scope.spawn(move || {
                    pool.install(|| {
                        let out = m.forward(x.clone());
                        let _: f32 = out.action.magnitude.sum().into_scalar();
                    })
                });
            }
        });
    });

    let ad: Vec<Device> = plain.iter().map(|d| d.clone().autodiff()).collect();
    let model = cfg.init(&device.clone().autodiff())?;
    let chunks: Vec<Chunk> = (0..r)
        .map(|k| Chunk::new(cfg, b, tokens, &ad[k % ad.len()]))
        .collect();
    let mut optim = AdamWConfig::new()
        .with_weight_decay(0.01)
        .with_grad_clipping(Some(GradientClippingConfig::Norm(1.0)))
        .init();
    let weight = 1.0 / r as f32;
    let mut slot = Some(model);
    let (mut scatter_s, mut gather_s, mut optim_s, mut steps) = (0.0, 0.0, 0.0, 0u32);
    let mut optim_steps = 0u32;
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
        let clock = Instant::now();
        slot = Some(optim.step(1e-4, m, grads));
        optim_s += clock.elapsed().as_secs_f64();
        optim_steps += 1;
    });
    if let Some(e) = failed {
        return Err(e.into());
    }
    drop(slot.context("model lost")?);
    let ms = |s: f64, n: u32| {
        if n == 0 {
            f64::NAN
        } else {
            1e3 * s / f64::from(n)
        }
    };
    Ok((
        forward,
        train,
        [
            ms(scatter_s, steps),
            ms(gather_s, steps),
            ms(optim_s, optim_steps),
        ],
    ))
}

/// A burn row's figures over the rounds: forward, train and the serial
/// parts' milliseconds.
type Measured = (Rate, Rate, [f64; 3]);

pub(crate) fn run(args: &Args) -> Result<()> {
    let mut rows: Vec<Vec<DeviceSpec>> = args
        .devices
        .split(',')
        .map(|s| {
            let spec: DeviceSpec = s.trim().parse().with_context(|| format!("--devices {s}"))?;
            Ok(vec![spec])
        })
        .collect::<Result<_>>()?;
    if !args.spread.is_empty() {
        rows.push(args.spread.clone());
    }
    let remote = rows.iter().flatten().any(DeviceSpec::is_remote);
    let rounds = args.rounds.max(1);
    println!(
        "CPU: {} ({}); {}",
        machine::cpu_model(),
        machine::host_simd(),
        machine::our_simd()
    );
    println!();
    println!(
        "| preset | backend | forward batches/s | train steps/s | forward vs PyTorch | train vs PyTorch | forward / train GFLOP/s | train % of GEMM | cores busy (forward / train) | replicas / gradients / optimizer ms per step |"
    );
    println!("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|");
    let mut notes = Vec::new();
    let mut gemm_all = Vec::new();
    let flex = DeviceChoice::Flex.device()?;
    for name in args.presets.split(',').map(str::trim) {
        let cfg = preset(name)?;
        let mut reference: Vec<Option<torch::Reference>> = Vec::new();
        let mut ours: Vec<Vec<Measured>> = vec![Vec::new(); rows.len()];
        let mut gemm = Vec::new();
        let (fwd_flops, train_flops) = flops::per_batch(&cfg, &BenchShape::DEFAULT, args.batch);
        let call = torch::Call {
            python: &args.python,
            preset: name,
            batch: args.batch,
            threads: args.threads,
            seconds: args.seconds,
        };
        for round in 1..=rounds {
            eprintln!("{name}, round {round} of {rounds}: PyTorch ...");
            match torch::reference(&call) {
                Ok(r) => reference.push(Some(r)),
                Err(why) => {
                    if round == 1 {
                        notes.push(format!("{name}: PyTorch {why}"));
                    }
                    reference.push(None);
                }
            }
            for (spread, row) in rows.iter().zip(&mut ours) {
                eprintln!("{name}, round {round} of {rounds}: {} ...", label(spread));
                row.push(measure(&cfg, spread, args)?);
            }
            eprintln!("{name}, round {round} of {rounds}: GEMM rate ...");
            let (flops, product) = machine::gemm_product(&flex, machine::GEMM_SIDE);
            gemm.push(rate(args.seconds, product).per_s * flops / 1e9);
        }
        let gemm_rate = median(gemm.clone());
        gemm_all.extend(gemm);
        let gflops = |per_s: f64, flops: f64| per_s * flops / 1e9;
        let share = |per_s: f64| 100.0 * gflops(per_s, train_flops) / gemm_rate;
        let took: Vec<&torch::Reference> = reference.iter().flatten().collect();
        let med =
            |f: &dyn Fn(&torch::Reference) -> f64| median(took.iter().map(|r| f(r)).collect());
        if let Some(first) = took.first() {
            let (f, t) = (med(&|r| r.forward.per_s), med(&|r| r.train.per_s));
            println!(
                "| {name} | PyTorch {} CPU ({}), {} threads | {f:.2} | {t:.2} | 1.00 | 1.00 | {:.1} / {:.1} | {:.1} | {:.2} / {:.2} | - |",
                first.version,
                first.capability,
                args.threads,
                gflops(f, fwd_flops),
                gflops(t, train_flops),
                share(t),
                med(&|r| r.forward.cores),
                med(&|r| r.train.cores),
            );
        }
        let ref_forward: Vec<Option<f64>> = reference
            .iter()
            .map(|r| r.as_ref().map(|r| r.forward.per_s))
            .collect();
        let ref_train: Vec<Option<f64>> = reference
            .iter()
            .map(|r| r.as_ref().map(|r| r.train.per_s))
            .collect();
        for (spread, row) in rows.iter().zip(&ours) {
            let col = |f: &dyn Fn(&Measured) -> f64| -> Vec<f64> { row.iter().map(f).collect() };
            let (forward, train) = (col(&|m| m.0.per_s), col(&|m| m.1.per_s));
            let ms = |k: usize| median(col(&|m| m.2[k]));
            let replicas = match args.replicas {
                0 | 1 => String::new(),
                n => format!(", {n} replicas"),
            };
            let serial = if ms(1).is_nan() {
                format!("- / - / {:.2}", ms(2))
            } else {
                format!("{:.2} / {:.2} / {:.2}", ms(0), ms(1), ms(2))
            };
            let (f, t) = (median(forward.clone()), median(train.clone()));
            println!(
                "| {name} | {}{replicas} | {f:.2} | {t:.2} | {} | {} | {:.1} / {:.1} | {:.1} | {:.2} / {:.2} | {serial} |",
                label(spread),
                ratio_cell(&forward, &ref_forward),
                ratio_cell(&train, &ref_train),
                gflops(f, fwd_flops),
                gflops(t, train_flops),
                share(t),
                median(col(&|m| m.0.cores)),
                median(col(&|m| m.1.cores)),
            );
        }
        if remote {
            notes.push(moved(name, &cfg, &flex, args.replicas.max(1))?);
        }
        notes.push(format!(
            "{name}: {:.4} GFLOP per forward and {:.4} per train step of {} samples (counted from the shapes, xtask/src/bench_model/flops.rs); GEMM rate {gemm_rate:.1} GFLOP/s (median of the rounds)",
            fwd_flops / 1e9,
            train_flops / 1e9,
            args.batch
        ));
    }
    println!();
    println!(
        "batch {} ({} per replica), {} s per figure, {rounds} rounds with PyTorch and burn alternated: rates are the rounds' medians, ratios the median of the rounds' ratios (their range in brackets); cores busy = process CPU time / wall time; GFLOP/s = the counted model FLOPs times the rate; % of GEMM = train GFLOP/s over the GEMM rate of the same run (burn's matmul on flex, {n} x {n} f32, every core; all rounds {:?} GFLOP/s)",
        args.batch,
        args.batch / args.replicas.max(1),
        args.seconds,
        gemm_all
            .iter()
            .map(|g| (g * 10.0).round() / 10.0)
            .collect::<Vec<_>>(),
        n = machine::GEMM_SIDE,
    );
    for n in notes {
        println!("{n}");
    }
    Ok(())
}

/// A row's devices, comma-separated.
fn label(spread: &[DeviceSpec]) -> String {
    let names: Vec<String> = spread.iter().map(ToString::to_string).collect();
    names.join(",")
}

/// What a train step moves per worker replica: the parameters there, the
/// gradients back (f32 each), besides the replica's part of the batch.
fn moved(name: &str, cfg: &ForeFlyConfig, device: &Device, replicas: usize) -> Result<String> {
    let params = cfg.init(device)?.num_params();
    let mb = params as f64 * 4.0 / 1e6;
    Ok(format!(
        "{name}: {params} parameters: each train step sends {mb:.2} MB of parameters to every replica on a worker and brings {mb:.2} MB of gradients back ({replicas} replicas per step)"
    ))
}
