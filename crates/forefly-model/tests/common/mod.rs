//! Inputs shared by the model's integration tests.

#![allow(dead_code, unreachable_pub)]

use burn::tensor::{Device, Int, Tensor, TensorData};
use forefly_model::ForeFlyInput;

/// A tiny-preset batch: `b` samples, `instr` instruction tokens then
/// `pad_instr` padding, `route` route tokens then `pad_route` padding (junk).
pub fn input(
    b: usize,
    instr: usize,
    pad_instr: usize,
    route: usize,
    pad_route: usize,
    device: &Device,
) -> ForeFlyInput {
    let d = 32;
    let mask = |valid: usize, total: usize| {
        let v: Vec<bool> = (0..b * total).map(|i| i % total >= valid).collect();
        forefly_model::mask(&v, [b, total], device)
    };
    let ids: Vec<i64> = (0..b * (instr + pad_instr))
        .map(|i| {
            if i % (instr + pad_instr) < instr {
                3 + (i % 7) as i64
            } else {
                0
            }
        })
        .collect();
    // Host-generated values: the device's seeded generator is shared by the
    // tests running in parallel threads, so two draws would not repeat.
    let views = values([b, 85, d], 0.0, 1.0, 1.0, device);
    let recent = values([b, 2 * 17, d], 0.0, 1.0, 2.0, device);
    let route_t = values([b, route, d], 0.0, 1.0, 3.0, device);
    let traj = values([b, 16, 3], 0.0, 1.0, 4.0, device);
    let route_all = if pad_route == 0 {
        route_t
    } else {
        let junk = values([b, pad_route, d], 3.0, 2.0, 5.0, device);
        Tensor::cat(vec![route_t, junk], 1)
    };
    ForeFlyInput {
        instruction: Tensor::<2, Int>::from_data(
            TensorData::new(ids, [b, instr + pad_instr]),
            device,
        ),
        instruction_pad: mask(instr, instr + pad_instr),
        trajectory: traj,
        trajectory_pad: mask(10, 16),
        views,
        recent,
        recent_pad: mask(34, 34),
        route: route_all,
        route_pad: mask(route, route + pad_route),
        guidance: None,
        down_pairs: None,
    }
}

/// Deterministic pseudo-random values in `mean ± scale` (stream `salt`).
pub fn values(dims: [usize; 3], mean: f32, scale: f32, salt: f32, device: &Device) -> Tensor<3> {
    let n = dims.iter().product::<usize>();
    let v: Vec<f32> = (0..n)
        .map(|i| {
            let h = ((i as f32 * 12.9898 + salt * 78.233).sin() * 43758.547).fract();
            mean + scale * (2.0 * h - 1.0)
        })
        .collect();
    Tensor::from_data(TensorData::new(v, dims), device)
}

/// `x` on `device`.
pub fn to_device(x: ForeFlyInput, device: &Device) -> ForeFlyInput {
    ForeFlyInput {
        instruction: x.instruction.to_device(device),
        instruction_pad: forefly_model::mask_to_device(x.instruction_pad, device),
        trajectory: x.trajectory.to_device(device),
        trajectory_pad: forefly_model::mask_to_device(x.trajectory_pad, device),
        views: x.views.to_device(device),
        recent: x.recent.to_device(device),
        recent_pad: forefly_model::mask_to_device(x.recent_pad, device),
        route: x.route.to_device(device),
        route_pad: forefly_model::mask_to_device(x.route_pad, device),
        guidance: x.guidance.map(|g| g.to_device(device)),
        down_pairs: x.down_pairs.map(|p| p.to_device(device)),
    }
}

/// Largest absolute difference of two tensors' values (on the host).
pub fn max_diff<const D: usize>(a: Tensor<D>, b: Tensor<D>) -> f32 {
    let host =
        |t: Tensor<D>| -> Vec<f32> { t.into_data().convert::<f32>().try_to_vec().expect("f32") };
    host(a)
        .iter()
        .zip(&host(b))
        .map(|(p, q)| (p - q).abs())
        .fold(0.0f32, f32::max)
}
