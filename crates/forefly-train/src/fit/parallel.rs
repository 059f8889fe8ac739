//! Data-parallel replicas of one training step, on one device or several:
//! the scheme of burn-train 0.22's `ExecutionStrategy::MultiDevice` with
//! `MultiDeviceOptim::OptimMainDevice` (one replica per device on its own
//! thread, each replica's gradients moved to the main device with
//! [`GradientsParams::to_device`] and summed there with burn's
//! [`GradientsAccumulator`], one optimizer step on the main device), called
//! from our stage loop. burn's collective all-reduce (its DDP strategy) is
//! not used: burn 0.22.1 implements it for CUDA only (docs/scale.md).

use std::time::Instant;

use burn::module::Module;
use burn::optim::{GradientsAccumulator, GradientsParams};
use burn::tensor::Device;
use forefly_agent::{scoped_parts, thread_pools};
use forefly_model::ForeFly;

use crate::error::{Result, TrainError};

/// A copy of `model` with its own autodiff leaves (the same parameter ids
/// and values, gradients required where `model` requires them), for a
/// data-parallel replica: the replicas' graphs share no node, so burn runs
/// them side by side. Built as `valid().train()`, not `fork`: burn 0.22's
/// `fork` moves each parameter with an autodiff `to_device` before
/// detaching it, and those never-backwarded nodes stay in burn-autodiff's
/// global graph registry, which every `backward` then sweeps
/// (`GraphCleaner::cleanup_orphaned_entries`): a long run's steps got
/// slower and slower (docs/perf.md).
pub fn replica(model: &ForeFly) -> ForeFly {
    model.valid().train()
}

/// [`replica`] on another autodiff `device`: the plain values are copied
/// there (`valid().to_device(..).train()`, no autodiff node is recorded).
pub fn replica_on(model: &ForeFly, device: &Device) -> ForeFly {
    model.valid().to_device(&device.clone().inner()).train()
}

/// What the replicas of one step give back.
pub struct ParallelGrads<T> {
    /// Each part's own output, in part order.
    pub parts: Vec<T>,
    /// The sum of the parts' gradients, on the main device.
    pub grads: GradientsParams,
    /// Seconds spent building the replicas (on another device: copying the
    /// parameters there), the broadcast half of an all-reduce.
    pub scatter_s: f64,
    /// Seconds spent moving the gradients to the main device and summing
    /// them (after every replica finished), the reduce half.
    pub gather_s: f64,
}

/// Runs `part(k, replica, device)` for `k` in `0..parts`, each on its own
/// thread with its own replica of `model` on `devices[k % devices.len()]`
/// (`model`'s own device, the main one, is usually `devices[0]`; a worker's
/// device over burn's remote backend is one more), and sums the parts'
/// gradients on the main device in part order, so the result does not
/// depend on which thread finishes first. A part that fails on its device
/// (a worker gone: burn panics at the first read) is
/// [`TrainError::Replica`] naming the device's index in `devices`.
pub fn parallel_grads<T: Send>(
    model: &ForeFly,
    devices: &[Device],
    parts: usize,
    part: impl Fn(usize, &ForeFly, &Device) -> (T, GradientsParams) + Sync,
) -> Result<ParallelGrads<T>> {
    let Some(first) = devices.first() else {
        return Err(TrainError::InvalidRun {
            field: "devices",
            value: String::new(),
            reason: "at least one device",
        });
    };
    let main = model
        .devices()
        .into_iter()
        .next()
        .unwrap_or_else(|| first.clone());
    let main = &main;
    let part = &part;
    let clock = Instant::now();
    let replicas: Vec<(ForeFly, usize)> = (0..parts)
        .map(|k| {
            let at = k % devices.len();
            let device = &devices[at];
            if device == main {
                Ok((replica(model), at))
            } else {
                on_device(at, || (replica_on(model, device), at))
            }
        })
        .collect::<Result<_>>()?;
    let scatter_s = clock.elapsed().as_secs_f64();
    let pools = thread_pools(parts)?;
    let outputs: Vec<(T, GradientsParams)> = scoped_parts(
        replicas.into_iter().zip(pools.iter()).enumerate(),
        "a training replica",
        |(k, ((replica, at), pool))| {
            let device = &devices[at];
            on_device(at, || pool.install(|| part(k, &replica, device)))
        },
    )?;
    let clock = Instant::now();
    let home = main.clone().inner();
    let mut acc = GradientsAccumulator::<ForeFly>::new();
    let mut out = Vec::with_capacity(outputs.len());
    for (k, (t, g)) in outputs.into_iter().enumerate() {
        let at = k % devices.len();
        let g = if &devices[at] == main {
            g
        } else {
            on_device(at, || g.to_device(&home, model))?
        };
        acc.accumulate(model, g);
        out.push(t);
    }
    let grads = acc.grads();
    Ok(ParallelGrads {
        parts: out,
        grads,
        scatter_s,
        gather_s: clock.elapsed().as_secs_f64(),
    })
}

/// `f`, with a panic on replica device `at` (burn's remote backend panics
/// when a worker is gone) turned into [`TrainError::Replica`].
fn on_device<R>(at: usize, f: impl FnOnce() -> R) -> Result<R> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)).map_err(|p| {
        let reason = p
            .downcast_ref::<String>()
            .cloned()
            .or_else(|| p.downcast_ref::<&str>().map(|s| (*s).to_owned()))
            .unwrap_or_else(|| "it panicked".to_owned());
        // burn's messages run over several lines: one line, for the log.
        let reason = reason.split_whitespace().collect::<Vec<_>>().join(" ");
        TrainError::Replica { device: at, reason }
    })
}
