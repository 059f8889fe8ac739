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
/// (`devices[0]` is the main device, where `model` lives), and sums the
/// parts' gradients on the main device in part order, so the result does not
/// depend on which thread finishes first.
pub fn parallel_grads<T: Send>(
    model: &ForeFly,
    devices: &[Device],
    parts: usize,
    part: impl Fn(usize, &ForeFly, &Device) -> (T, GradientsParams) + Sync,
) -> Result<ParallelGrads<T>> {
    let Some(main) = devices.first() else {
        return Err(TrainError::InvalidRun {
            field: "devices",
            value: String::new(),
            reason: "at least one device",
        });
    };
    let part = &part;
    let clock = Instant::now();
    let replicas: Vec<(ForeFly, &Device)> = (0..parts)
        .map(|k| {
            let device = &devices[k % devices.len()];
            if device == main {
                (replica(model), device)
            } else {
                (replica_on(model, device), device)
            }
        })
        .collect();
    let scatter_s = clock.elapsed().as_secs_f64();
    let pools = thread_pools(parts)?;
    let outputs: Vec<(T, GradientsParams)> = scoped_parts(
        replicas.into_iter().zip(pools.iter()).enumerate(),
        "a training replica",
        |(k, ((replica, device), pool))| {
            Ok::<_, TrainError>(pool.install(|| part(k, &replica, device)))
        },
    )?;
    let clock = Instant::now();
    let home = main.clone().inner();
    let mut acc = GradientsAccumulator::<ForeFly>::new();
    let mut out = Vec::with_capacity(outputs.len());
    for (k, (t, g)) in outputs.into_iter().enumerate() {
        let g = if &devices[k % devices.len()] == main {
            g
        } else {
            g.to_device(&home, model)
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
