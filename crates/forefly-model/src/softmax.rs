//! The attention softmax of the LLM (Sec. 3.4), with a cheaper gradient
//! than burn 0.22's autodiff gives it.
//!
//! burn-autodiff 0.22.1 has no softmax of its own: on a recorded graph it
//! runs the decomposition `max / sub / exp / sum / div`, op by op, and the
//! backward of its `exp` computes `exp` of the input again. On the CPU
//! backends that `exp` is scalar, one element at a time, so the attention
//! scores' two `exp` passes were a quarter of a training step's time
//! (docs/perf.md). Here the probabilities are computed once, off the graph
//! (on a CPU backend by `cpu_kernels`' vectorised row pass, elsewhere by the
//! backend's own fused softmax), and the gradient is attached with cheap
//! elementwise ops.

use burn::tensor::{Bool, Tensor};

use crate::cpu_kernels::masked_softmax_untracked;

/// Softmax over the last axis of `scores`, the `masked` entries (`true`)
/// excluded: probability 0 there.
///
/// On a recorded graph the value is `p = softmax(mask_fill(scores))`
/// computed without autodiff, and the result is `p * (1 + z - Σ_j p_j z_j)`
/// with `z = scores - scores.detach()`: its value is `p` exactly (`z` is 0)
/// and its gradient is the softmax Jacobian `diag(p) - p pᵀ`, the same as
/// the decomposed softmax's (to float rounding). A masked key has `p_j = 0`
/// and gets no gradient, as through `mask_fill`.
///
/// # Shapes
/// - scores: `[B, H, L, L]`; masked: `[B, 1, L, L]` or `[B, H, L, L]` ->
///   `[B, H, L, L]`
pub(crate) fn masked_softmax(scores: Tensor<4>, masked: Tensor<4, Bool>) -> Tensor<4> {
    if !scores.is_tracked() {
        return masked_softmax_untracked(scores, masked);
    }
    let p = masked_softmax_untracked(scores.clone().inner(), masked.inner());
    let z = scores.clone() - scores.detach();
    let mean = (z.clone() * p.clone()).sum_dim(3);
    p * (z - mean).add_scalar(1.0)
}

/// `softmax(mask_fill(scores, -inf))` over the last axis in burn's own ops
/// (the decomposed softmax on a recorded graph): the tests' reference.
///
/// # Shapes
/// - scores: `[B, H, L, L]`; masked: broadcastable to it -> `[B, H, L, L]`
#[cfg(test)]
fn filled_softmax(scores: Tensor<4>, masked: Tensor<4, Bool>) -> Tensor<4> {
    burn::tensor::activation::softmax(scores.mask_fill(masked, f32::NEG_INFINITY), 3)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::DeviceChoice;
    use crate::mask::mask;
    use burn::tensor::{Distribution, TensorData};

    fn host(t: Tensor<4>) -> Vec<f32> {
        t.into_data().convert::<f32>().try_to_vec().expect("f32")
    }

    #[test]
    fn value_and_gradient_match_the_decomposed_softmax() {
        for choice in [DeviceChoice::Flex, DeviceChoice::Ndarray] {
            let device = choice.device().expect("cpu").autodiff();
            let [b, h, l] = [2, 3, 7];
            let x = Tensor::<4>::random([b, h, l, l], Distribution::Normal(0.0, 3.0), &device);
            // Key padding: the last two keys of the second sample, and one
            // key of the first.
            let flags: Vec<bool> = (0..b * l * l)
                .map(|i| {
                    let (s, key) = (i / (l * l), i % l);
                    (s == 1 && key >= l - 2) || (s == 0 && key == 3)
                })
                .collect();
            let masked = mask(&flags, [b, 1, l, l], &device);
            let weights =
                Tensor::<4>::random([b, h, l, l], Distribution::Normal(0.0, 1.0), &device);
            let run = |f: fn(Tensor<4>, Tensor<4, Bool>) -> Tensor<4>| {
                let leaf = x.clone().detach().require_grad();
                let y = f(leaf.clone(), masked.clone());
                let loss = (y.clone() * weights.clone()).sum();
                let grads = loss.backward();
                let g = leaf.grad(&grads).expect("a gradient");
                (host(y.inner()), host(g))
            };
            let (y, g) = run(masked_softmax);
            let (y_ref, g_ref) = run(filled_softmax);
            for (k, (a, r)) in y.iter().zip(&y_ref).enumerate() {
                assert!((a - r).abs() <= 1e-6, "{choice:?} value {k}: {a} vs {r}");
            }
            for (k, (a, r)) in g.iter().zip(&g_ref).enumerate() {
                assert!((a - r).abs() <= 1e-5, "{choice:?} gradient {k}: {a} vs {r}");
            }
            // Masked keys: probability and gradient exactly 0.
            for (k, &m) in flags.iter().enumerate() {
                if m {
                    let (s, rest) = (k / (l * l), k % (l * l));
                    for head in 0..h {
                        let at = (s * h + head) * l * l + rest;
                        assert_eq!(y[at], 0.0, "{choice:?} masked value {at}");
                        assert_eq!(g[at], 0.0, "{choice:?} masked gradient {at}");
                    }
                }
            }
        }
    }

    #[test]
    fn off_the_graph_it_is_the_plain_softmax() {
        let device = DeviceChoice::Flex.device().expect("flex");
        let x = Tensor::<4>::from_data(
            TensorData::new(vec![0.0f32, 1.0, 2.0, 3.0], [1, 1, 1, 4]),
            &device,
        );
        let masked = mask(&[false, false, false, true], [1, 1, 1, 4], &device);
        let y = host(masked_softmax(x, masked));
        let e = [1.0f32, 1.0f32.exp(), 2.0f32.exp()];
        let sum: f32 = e.iter().sum();
        let want = [e[0] / sum, e[1] / sum, e[2] / sum, 0.0];
        for (a, w) in y.iter().zip(&want) {
            assert!((a - w).abs() <= 1e-6, "{y:?} vs {want:?}");
        }
    }
}
