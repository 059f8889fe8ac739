//! The benchmark's synthetic batch: the inputs and loss targets that
//! `scripts/bench_model_torch.py` builds too, and one replica's gradients.

use burn::optim::GradientsParams;
use burn::tensor::{Device, Distribution, Int, Tensor, TensorData};
use forefly_losses::{LossBatch, Objective};
use forefly_model::{ForeFly, ForeFlyConfig, ForeFlyInput};

/// The batch of `scripts/bench_model_torch.py` (`tokens`: the
/// instruction, view, recent-memory and route token counts of the bench's
/// `BenchShape`, by default 24, 85, 68 and 6), the last 4 instruction tokens
/// and the first half of the trajectory slots padding.
pub(super) fn input(
    cfg: &ForeFlyConfig,
    b: usize,
    tokens: [usize; 4],
    device: &Device,
) -> ForeFlyInput {
    let d = cfg.llm.d_model;
    let [instr, views, recent, route] = tokens;
    let k = cfg.trajectory_points;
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
        views: normal([b, views, d]),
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
        down_pairs: None,
    }
}

/// One replica's share of a batch: inputs and targets.
pub(super) struct Chunk {
    pub(super) x: ForeFlyInput,
    target_p: Tensor<3>,
    target_c: Tensor<3>,
    target_dir: Tensor<2>,
    target_mag: Tensor<1>,
}

impl Chunk {
    pub(super) fn new(cfg: &ForeFlyConfig, b: usize, tokens: [usize; 4], device: &Device) -> Self {
        let (n, d) = (cfg.n_foresight, cfg.llm.d_model);
        let normal =
            |dims: [usize; 3]| Tensor::<3>::random(dims, Distribution::Normal(0.0, 1.0), device);
        let dir = Tensor::<2>::random([b, 3], Distribution::Normal(0.0, 1.0), device);
        Self {
            x: input(cfg, b, tokens, device),
            target_p: normal([b, n, d]),
            target_c: normal([b, n, d]),
            target_dir: dir.clone() / dir.square().sum_dim(1).sqrt(),
            target_mag: Tensor::<1>::random([b], Distribution::Uniform(0.0, 1.0), device),
        }
    }

    /// Forward, `weight * (L_W + L_A)`, backward: the gradients of `model`.
    pub(super) fn grads(&self, model: &ForeFly, weight: f32) -> GradientsParams {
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
            target_logit: None,
            target_below: None,
            class_logits: None,
            colour_logits: None,
            target_class: None,
            target_colour: None,
        };
        let (loss, _) = Objective::paper().forward(&batch);
        GradientsParams::from_grads((loss * weight).backward(), model)
    }
}
