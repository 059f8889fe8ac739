//! The model FLOPs of one bench-model forward and train step, counted from
//! the shapes (issue 20): every matrix product of the network, a
//! multiply-add counted as 2 FLOPs.
//!
//! Counted: every linear layer on the rows it is applied to (the LLM's
//! q/k/v/o and SwiGLU projections, the trajectory point embedding, the
//! guidance embedding, `g`, the action head's attentions, FiLM, bias and
//! MLP, the priming attentions), and the attention products (`QKᵀ` and
//! `AV`, full `L x L` as burn computes them, masked entries included).
//! Not counted: the frozen `ψ` (its features are the bench's inputs, as
//! the training loop caches them), softmax, norms, RoPE, activations and
//! the optimizer's elementwise update (their work grows with the tensors'
//! sizes, not with a product of two widths). A train step is the forward
//! plus twice its products for the backward (the gradients of each
//! product's two operands), the usual 3x.

use forefly_model::{ForeFlyConfig, HeadVariant};

/// The token counts of the bench's batch ([`super::input`]): 24 instruction
/// tokens, 85 view tokens (5 x 17), a recent memory of 4 frames (68
/// tokens) and 6 route tokens; the trajectory has the config's points.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct BenchShape {
    pub(crate) instruction: usize,
    pub(crate) views: usize,
    pub(crate) recent: usize,
    pub(crate) route: usize,
}

impl BenchShape {
    /// The shape `scripts/bench_model_torch.py` also builds.
    pub(crate) const DEFAULT: Self = Self {
        instruction: 24,
        views: 85,
        recent: 68,
        route: 6,
    };

    /// The instruction, view, recent-memory and route token counts, in the
    /// order the bench's batch builder takes them.
    pub(crate) const fn tokens(self) -> [usize; 4] {
        [self.instruction, self.views, self.recent, self.route]
    }
}

/// FLOPs of `rows x d_in` times `d_in x d_out`.
fn linear(rows: usize, d_in: usize, d_out: usize) -> f64 {
    2.0 * (rows * d_in * d_out) as f64
}

/// burn's `MultiHeadAttention` (width `d`): q and output projections on
/// the `lq` query rows, k and v on the `lk` context rows, and the two
/// products `QKᵀ` and `AV` (`lq x lk x d` each, summed over heads).
fn mha(lq: usize, lk: usize, d: usize) -> f64 {
    2.0 * linear(lq, d, d) + 2.0 * linear(lk, d, d) + 2.0 * linear(lq, lk, d)
}

/// Sequence length of the LLM's input for `cfg` on `shape`.
pub(crate) fn sequence_len(cfg: &ForeFlyConfig, shape: &BenchShape) -> usize {
    shape.instruction
        + cfg.trajectory_points
        + usize::from(cfg.guidance_dims > 0)
        + shape.views
        + if cfg.proximal { cfg.n_foresight } else { 0 }
        + if cfg.route_critical {
            cfg.n_foresight
        } else {
            0
        }
        + cfg.n_action_queries
}

/// FLOPs of one forward pass of one sample.
pub(crate) fn forward_per_sample(cfg: &ForeFlyConfig, shape: &BenchShape) -> f64 {
    let llm = &cfg.llm;
    let d = llm.d_model;
    let l = sequence_len(cfg, shape);
    let (q_width, kv_width) = (llm.n_heads * llm.head_dim, llm.n_kv_heads * llm.head_dim);
    let layer = linear(l, d, q_width)
        + 2.0 * linear(l, d, kv_width)
        + linear(l, q_width, d)
        + 2.0 * linear(l, l, q_width)
        + 3.0 * linear(l, d, llm.d_ff);
    let mut total = layer * llm.n_layers as f64;
    total += linear(cfg.trajectory_points, 3, d);
    if cfg.guidance_dims > 0 {
        total += linear(1, cfg.guidance_dims, d);
    }
    let (np, nc, na) = (cfg.n_foresight, cfg.n_foresight, cfg.n_action_queries);
    if cfg.priming {
        total += mha(np, shape.recent, d) + mha(nc, shape.route, d);
    }
    let latents = if cfg.proximal { np } else { 0 } + if cfg.route_critical { nc } else { 0 };
    total += linear(latents, d, d);
    total += match cfg.effective_head() {
        HeadVariant::Mlp => 0.0,
        HeadVariant::DirectDualFuture => mha(na, np + nc, d),
        HeadVariant::FgarNoBias => mha(na, np, d) + mha(na, nc, d) + linear(na, d, 2 * d),
        HeadVariant::Fgar => {
            mha(na, np, d) + 2.0 * mha(na, nc, d) + linear(na, d, 2 * d) + linear(na, d, d)
        }
    };
    // φ_act on the mean of the action queries' states.
    total += linear(1, d, d) + linear(1, d, 4);
    if cfg.target_probe {
        total += linear(1, d, 1);
    }
    total
}

/// FLOPs of one forward and one train step of a batch of `batch` samples.
pub(crate) fn per_batch(cfg: &ForeFlyConfig, shape: &BenchShape, batch: usize) -> (f64, f64) {
    let forward = forward_per_sample(cfg, shape) * batch as f64;
    (forward, 3.0 * forward)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The tiny preset by hand: d 32, 2 layers, 4 query heads and 2
    /// key/value heads of width 8, SwiGLU 64; 16 trajectory points, 17 + 17
    /// foresight queries, 4 action queries, FGAR, priming, no guidance.
    #[test]
    fn the_tiny_preset_by_hand() {
        let cfg = ForeFlyConfig::tiny();
        let shape = BenchShape::DEFAULT;
        // L = 24 + 16 + 85 + 17 + 17 + 4.
        assert_eq!(sequence_len(&cfg, &shape), 163);
        let l = 163.0f64;
        // Per layer: q 2·L·32·32, k and v 2·L·32·16 each, o 2·L·32·32,
        // QKᵀ and AV 2·L·L·32 each, gate/up/down 2·L·32·64 each.
        let layer = 2.0 * l * 32.0 * 32.0 * 2.0
            + 2.0 * 2.0 * l * 32.0 * 16.0
            + 2.0 * 2.0 * l * l * 32.0
            + 3.0 * 2.0 * l * 32.0 * 64.0;
        assert_eq!(layer, 6_405_248.0);
        let mha = |lq: f64, lk: f64| 4.0 * lq * 1024.0 + 4.0 * lk * 1024.0 + 4.0 * lq * lk * 32.0;
        let rest = 2.0 * 16.0 * 3.0 * 32.0           // trajectory points
            + mha(17.0, 68.0) + mha(17.0, 6.0)        // priming
            + 2.0 * 34.0 * 1024.0                     // g on 34 latents
            + mha(4.0, 17.0) + 2.0 * mha(4.0, 17.0)   // FGAR: Attn_p, Attn_c, Attn_b
            + 2.0 * 4.0 * 32.0 * 64.0 + 2.0 * 4.0 * 1024.0 // FiLM, φ_bias
            + 2.0 * 1024.0 + 2.0 * 32.0 * 4.0         // φ_act
            + 0.0; // no probe in the preset
        let want = 2.0 * layer + rest;
        assert_eq!(forward_per_sample(&cfg, &shape), want);
        assert_eq!(want, 13_797_632.0);
        let (f, t) = per_batch(&cfg, &shape, 16);
        assert_eq!(f, 16.0 * want);
        assert_eq!(t, 3.0 * f);
    }

    /// Without foresight the MLP head reads the action queries alone and the
    /// sequence loses the 34 foresight queries.
    #[test]
    fn no_foresight_counts_fewer_tokens_and_no_head_attention() {
        let mut cfg = ForeFlyConfig::tiny();
        cfg.proximal = false;
        cfg.route_critical = false;
        assert_eq!(sequence_len(&cfg, &BenchShape::DEFAULT), 129);
        assert!(
            forward_per_sample(&cfg, &BenchShape::DEFAULT)
                < forward_per_sample(&ForeFlyConfig::tiny(), &BenchShape::DEFAULT)
        );
    }
}
