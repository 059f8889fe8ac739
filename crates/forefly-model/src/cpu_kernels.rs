//! The LLM's two exp-heavy elementwise functions, SwiGLU's SiLU and the
//! attention softmax, computed in host memory when the tensors live on a CPU
//! backend (flex, ndarray), with an exp the compiler vectorises.
//!
//! burn 0.22.1's CPU backends map `f32::exp` over a buffer one element at a
//! time (glibc's scalar `expf`), on the calling thread, and burn-autodiff's
//! sigmoid recomputes it in the backward. In a training step of the small
//! preset that scalar `exp` was 16 % of the CPU time (docs/perf.md). On a CPU
//! backend a tensor's buffer is host memory, and moving it into and out of
//! `TensorData` is free when the buffer is unshared (one copy otherwise), so
//! these functions read it, run one fused pass over it (rows split across
//! rayon's current pool), and hand the result back. On any other device they
//! are burn's own ops: nothing here reaches a GPU's memory from the host.

use burn::tensor::activation::{silu as burn_silu, softmax};
use burn::tensor::{Bool, BoolStore, DType, Device, Tensor, TensorData};
use rayon::prelude::*;

/// Elements per rayon task of an elementwise pass.
const CHUNK: usize = 1 << 14;

/// `f` over `buf` in pieces of `piece` elements, split across rayon's
/// current pool; a buffer of one piece runs on the calling thread (from a
/// thread outside the pool, rayon would hand even one task to a pool worker
/// and wait for it: a wake-up per call that costs more than the small
/// tensors of the tiny preset take to compute).
fn pieces(buf: &mut [f32], piece: usize, f: impl Fn(&mut [f32]) + Sync + Send) {
    if buf.len() <= piece {
        f(buf);
    } else {
        buf.par_chunks_mut(piece).for_each(f);
    }
}

/// Whether `device` (or the device an autodiff device wraps) is a CPU backend.
pub(crate) fn on_cpu(device: &Device) -> bool {
    let plain = device.clone().without_autodiff();
    plain == Device::flex() || is_ndarray(&plain)
}

#[cfg(feature = "ndarray")]
#[allow(deprecated)] // burn 0.22 deprecates ndarray; forefly still offers it.
fn is_ndarray(device: &Device) -> bool {
    *device == Device::ndarray()
}

#[cfg(not(feature = "ndarray"))]
fn is_ndarray(_device: &Device) -> bool {
    false
}

/// `e^x` in single precision, without branches, so that a loop of it
/// vectorises: Cody-Waite reduction `x = n ln 2 + r`, `|r| <= ln 2 / 2`,
/// Cephes' degree-6 polynomial for `e^r` (within 2.5e-7 of libm's `expf`,
/// relative), and `2^n` built in the exponent bits (as `2^(n/2) 2^(n - n/2)`,
/// so that `n = 128` near `ln(f32::MAX)` stays finite). Below -87.3, where
/// `e^x` leaves `f32`'s normal range, it is 0 (no subnormals, which are slow
/// in the arithmetic that follows); above `ln(f32::MAX)` it is infinite; NaN
/// stays NaN.
#[inline(always)]
fn exp(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    const LN2_HI: f32 = 0.693_359_4;
    const LN2_LO: f32 = -2.121_944_4e-4;
    const LN_MAX: f32 = 88.722_84;
    // Adding and subtracting 1.5 * 2^23 rounds to the nearest integer.
    const ROUND: f32 = 12_582_912.0;
    let c = x.clamp(-87.3, LN_MAX);
    let t = c * LOG2E + ROUND;
    let n = t - ROUND;
    let r = c - n * LN2_HI - n * LN2_LO;
    let p = ((((1.987_569_1e-4 * r + 1.398_199_9e-3) * r + 8.333_452e-3) * r + 4.166_579_6e-2) * r
        + 1.666_666_5e-1)
        * r
        + 0.5;
    // The integer n sits in the low mantissa bits of t (integer ops only).
    let n = t.to_bits() as i32 - ROUND.to_bits() as i32;
    let half = n >> 1;
    let pow2 = |k: i32| f32::from_bits(((k + 127) as u32) << 23);
    let e = (p * r * r + r + 1.0) * pow2(half) * pow2(n - half);
    if x < -87.3 {
        0.0
    } else if x > LN_MAX {
        f32::INFINITY
    } else if x.is_nan() {
        x
    } else {
        e
    }
}

/// Runs `f` compiled for the widest vector instructions this CPU has
/// (pulp's run-time dispatch: AVX-512 where present, 16 lanes; else AVX2
/// and FMA, 8 lanes; else the baseline), so that the loops in it
/// vectorise: the same IEEE operations in the same order at every level
/// (Rust neither reassociates nor contracts them), so the same bits. Only
/// code inlined into the dispatched function gets them: `f` (a closure
/// marked `#[inline(always)]`) and every function it calls must be
/// inlined, or they run on the baseline's 4-lane SSE2 (as the softmax and
/// SiLU did, unnoticed, before 2026-12-23).
#[inline(always)]
fn vectorized(f: impl FnOnce()) {
    pulp::Arch::new().dispatch(f);
}

/// The logistic function `1 / (1 + e^-x)`.
#[inline(always)]
fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + exp(-x))
}

/// The host buffer of an `f32` tensor on a CPU backend: moved out without a
/// copy when the buffer is unshared and contiguous.
pub(crate) fn host<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data()
        .try_into_vec::<f32>()
        .expect("an f32 tensor of a CPU backend has its f32 values in host memory")
}

/// `values` as a tensor of `shape` on `device` (untracked).
fn tensor<const D: usize>(values: Vec<f32>, shape: [usize; D], device: &Device) -> Tensor<D> {
    Tensor::from_data(TensorData::new(values, shape), device)
}

/// SiLU, `x sigmoid(x)` (SwiGLU's gate, Sec. 3.4's Llama). On a CPU backend
/// one host pass computes the value and, on a recorded graph, the derivative
/// `c = s + x s (1 - s)`, attached as `y + c z` with `z = x - x.detach()`:
/// value `y` exactly (`z` is 0), gradient `c`. One `exp` per element instead
/// of burn-autodiff's two (its sigmoid recomputes the forward in the
/// backward).
///
/// # Shapes
/// - x: any -> the same
pub(crate) fn silu<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    let device = x.device();
    if !on_cpu(&device) || x.dtype() != DType::F32 {
        return burn_silu(x);
    }
    let shape = x.dims();
    if !x.is_tracked() {
        let mut y = host(x);
        pieces(&mut y, CHUNK, |chunk| {
            vectorized(
                #[inline(always)]
                || {
                    for v in chunk {
                        *v *= sigmoid(*v);
                    }
                },
            )
        });
        return tensor(y, shape, &device);
    }
    let mut y = host(x.clone().inner());
    let mut c = vec![0.0f32; y.len()];
    let pass = |(ys, cs): (&mut [f32], &mut [f32])| {
        vectorized(
            #[inline(always)]
            || {
                for (v, d) in ys.iter_mut().zip(cs) {
                    let s = sigmoid(*v);
                    let out = *v * s;
                    *d = s + out * (1.0 - s);
                    *v = out;
                }
            },
        )
    };
    if y.len() <= CHUNK {
        pass((&mut y, &mut c));
    } else {
        y.par_chunks_mut(CHUNK)
            .zip(c.par_chunks_mut(CHUNK))
            .for_each(pass);
    }
    let (y, c) = (tensor(y, shape, &device), tensor(c, shape, &device));
    let z = x.clone() - x.detach();
    y + z * c
}

/// `softmax(mask_fill(scores, masked, -inf))` over the last axis, off the
/// graph: on a CPU backend each row in one host pass (max, then `exp` and
/// sum, then the division), rows split across rayon's current pool; a row
/// whose every entry is masked is all zeros. Elsewhere burn's fused softmax.
///
/// # Shapes
/// - scores: `[B, H, L, L]` (untracked); masked: broadcastable to it ->
///   `[B, H, L, L]`
pub(crate) fn masked_softmax_untracked(scores: Tensor<4>, masked: Tensor<4, Bool>) -> Tensor<4> {
    let device = scores.device();
    let shape = scores.dims();
    // The host pass: f32 scores on a CPU backend, a mask that broadcasts
    // to them, its flags in host memory. Elsewhere burn's ops.
    let host_pass = (on_cpu(&device) && scores.dtype() == DType::F32)
        .then(|| MaskLayout::new(shape, masked.dims()))
        .flatten()
        .and_then(|layout| Some((layout, host_flags(masked.clone().into_data())?)));
    let Some((layout, flags)) = host_pass else {
        return softmax(scores.mask_fill(masked, f32::NEG_INFINITY), 3);
    };
    let mut p = host(scores);
    let row = shape[3].max(1);
    let rows_per_task = (CHUNK / row).max(1);
    // The mask is written into the rows in the same pass (each masked
    // entry -inf, as `mask_fill` would), so no masked copy of the scores
    // is made: the probabilities are those of `mask_fill` then the
    // softmax, bit for bit (a test checks it).
    let pass = |first_row: usize, rows: &mut [f32]| {
        vectorized(
            #[inline(always)]
            || {
                for (b, block) in rows.chunks_mut(ROWS * row).enumerate() {
                    let start = first_row + b * ROWS;
                    for (r, values) in block.chunks_mut(row).enumerate() {
                        layout.fill(start + r, values, &flags);
                    }
                    softmax_rows(block, row);
                }
            },
        )
    };
    if p.len() <= rows_per_task * row {
        pass(0, &mut p);
    } else {
        p.par_chunks_mut(rows_per_task * row)
            .enumerate()
            .for_each(|(k, rows)| pass(k * rows_per_task, rows));
    }
    tensor(p, shape, &device)
}

/// A Bool tensor's flags in host memory, in whichever of burn's three
/// layouts the backend stores them (`None` for data that is not Bool).
fn host_flags(data: TensorData) -> Option<Vec<bool>> {
    match data.dtype() {
        DType::Bool(BoolStore::Native) => data.as_slice::<bool>().ok().map(<[bool]>::to_vec),
        DType::Bool(BoolStore::U8) => data
            .as_slice::<u8>()
            .ok()
            .map(|v| v.iter().map(|&b| b != 0).collect()),
        DType::Bool(BoolStore::U32) => data
            .as_slice::<u32>()
            .ok()
            .map(|v| v.iter().map(|&b| b != 0).collect()),
        _ => None,
    }
}

/// Where the flags of a mask broadcast to `[B, H, L, K]` scores lie: each
/// axis' stride in the mask's row-major flags, 0 along a broadcast axis.
#[derive(Debug, Clone, Copy)]
struct MaskLayout {
    /// The scores' `[B, H, L]` (rows), for a row's index.
    rows: [usize; 3],
    /// The mask's strides along `B, H, L, K` (0 where broadcast).
    strides: [usize; 4],
}

impl MaskLayout {
    /// The layout of a mask of `mask` dims broadcast to `scores` dims, or
    /// `None` where it does not broadcast (then `mask_fill` says why).
    fn new(scores: [usize; 4], mask: [usize; 4]) -> Option<Self> {
        let mut strides = [0usize; 4];
        let mut step = 1usize;
        for axis in (0..4).rev() {
            if mask[axis] == scores[axis] {
                strides[axis] = step;
            } else if mask[axis] != 1 {
                return None;
            }
            step *= mask[axis];
        }
        Some(Self {
            rows: [scores[0], scores[1], scores[2]],
            strides,
        })
    }

    /// Sets the masked entries of row `r` (row-major over `[B, H, L]`) of
    /// the scores, `values`, to -inf.
    #[inline(always)]
    fn fill(&self, r: usize, values: &mut [f32], flags: &[bool]) {
        let [_, h, l] = self.rows;
        let (b, rest) = (r / (h * l), r % (h * l));
        let (head, i) = (rest / l, rest % l);
        let base = b * self.strides[0] + head * self.strides[1] + i * self.strides[2];
        if self.strides[3] == 1 {
            let len = values.len();
            for (v, &m) in values.iter_mut().zip(&flags[base..base + len]) {
                if m {
                    *v = f32::NEG_INFINITY;
                }
            }
        } else if flags[base] {
            values.fill(f32::NEG_INFINITY);
        }
    }
}

/// Rows softmaxed together by [`softmax_rows`].
const ROWS: usize = 8;

/// Softmax of each row of `len` entries of `block` (at most [`ROWS`] rows),
/// in place; `-inf` entries get exactly 0 and a row of them all zeros. The
/// max and the exp run along each row (the max over eight interleaved lanes,
/// exact in any order), and a row's masked tail (a causal row's future keys)
/// is set to 0 without either. Each row's sum runs in row order, as a sequential
/// sum does, so a masked key adds an exact 0 wherever it sits and padding
/// keys anywhere in a sequence leaves every other probability bit for bit the
/// same (what `Llama`'s padding promises; lanes along a row would regroup the
/// terms when padding shifts them); the rows' sums advance together, one
/// independent chain per row, instead of one chain at a time.
#[inline(always)]
fn softmax_rows(block: &mut [f32], len: usize) {
    let n = block.len() / len;
    let mut ends = [0usize; ROWS];
    for (r, row) in block.chunks_mut(len).enumerate() {
        let end = live_len(row);
        ends[r] = end;
        let (live, tail) = row.split_at_mut(end);
        tail.fill(0.0);
        let max = row_max(live);
        for v in live.iter_mut() {
            *v = exp(*v - max);
        }
    }
    let reach = ends.iter().take(n).copied().max().unwrap_or(0);
    let mut sum = [0.0f32; ROWS];
    for j in 0..reach {
        for (r, s) in sum.iter_mut().enumerate().take(n) {
            *s += block[r * len + j];
        }
    }
    for (r, row) in block.chunks_mut(len).enumerate() {
        if ends[r] > 0 {
            let inv = 1.0 / sum[r];
            for v in &mut row[..ends[r]] {
                *v *= inv;
            }
        }
    }
}

/// The length of `row` without its trailing `-inf` entries (0 when all are).
#[inline(always)]
fn live_len(row: &[f32]) -> usize {
    let masked = |v: &f32| *v == f32::NEG_INFINITY;
    let mut end = row.len();
    while end >= 8
        && row[end - 8..end]
            .iter()
            .fold(true, |all, v| all & masked(v))
    {
        end -= 8;
    }
    while end > 0 && masked(&row[end - 1]) {
        end -= 1;
    }
    end
}

/// The maximum of `r`, over eight interleaved lanes (so that it vectorises),
/// then across them.
#[inline(always)]
fn row_max(r: &[f32]) -> f32 {
    let mut acc = [f32::NEG_INFINITY; 8];
    let mut blocks = r.chunks_exact(8);
    for block in &mut blocks {
        for (a, &v) in acc.iter_mut().zip(block) {
            *a = a.max(v);
        }
    }
    let tail = blocks
        .remainder()
        .iter()
        .fold(f32::NEG_INFINITY, |a, &v| a.max(v));
    acc.iter().fold(tail, |a, &v| a.max(v))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::DeviceChoice;
    use burn::tensor::Distribution;

    fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
        t.into_data().convert::<f32>().try_to_vec().expect("f32")
    }

    #[test]
    fn exp_is_within_two_ulps_of_libm_over_the_normal_range() {
        let mut worst = 0.0f64;
        let mut x = -87.0f32;
        while x < 88.72 {
            let (a, want) = (exp(x), x.exp());
            worst = worst.max(((a - want) / want).abs() as f64);
            x += 0.0137;
        }
        assert!(worst <= 2.5e-7, "worst relative error {worst:e}");
        assert_eq!(exp(0.0), 1.0);
        assert!(exp(88.72).is_finite());
        assert_eq!(exp(f32::NEG_INFINITY), 0.0);
        assert_eq!(exp(-100.0), 0.0);
        assert_eq!(exp(100.0), f32::INFINITY);
        assert!(exp(f32::NAN).is_nan());
    }

    #[test]
    fn silu_value_and_gradient_match_burns_on_both_cpu_backends() {
        for choice in [DeviceChoice::Flex, DeviceChoice::Ndarray] {
            let device = choice.device().expect("cpu").autodiff();
            let x = Tensor::<3>::random([3, 7, 33], Distribution::Normal(0.0, 4.0), &device);
            let w = Tensor::<3>::random([3, 7, 33], Distribution::Normal(0.0, 1.0), &device);
            let run = |f: fn(Tensor<3>) -> Tensor<3>| {
                let leaf = x.clone().detach().require_grad();
                let y = f(leaf.clone());
                let grads = (y.clone() * w.clone()).sum().backward();
                (
                    values(y.inner()),
                    values(leaf.grad(&grads).expect("a gradient")),
                )
            };
            let (y, g) = run(silu);
            let (y_ref, g_ref) = run(burn_silu);
            for (k, (a, r)) in y.iter().zip(&y_ref).enumerate() {
                assert!(
                    (a - r).abs() <= 2e-6 * r.abs().max(1.0),
                    "{choice:?} value {k}: {a} vs {r}"
                );
            }
            for (k, (a, r)) in g.iter().zip(&g_ref).enumerate() {
                assert!(
                    (a - r).abs() <= 1e-5 * r.abs().max(1.0),
                    "{choice:?} gradient {k}: {a} vs {r}"
                );
            }
            // Off the graph: the value alone.
            let plain = values(silu(x.clone().inner()));
            assert_eq!(plain, y);
        }
    }

    #[test]
    fn softmax_rows_sum_to_one_and_masked_rows_are_zero() {
        let mut r = [0.0f32, f32::NEG_INFINITY, 1.0, 2.0];
        softmax_rows(&mut r, 4);
        let e = [1.0f32, 0.0, 1.0f32.exp(), 2.0f32.exp()];
        let sum: f32 = e.iter().sum();
        for (a, w) in r.iter().zip(e) {
            assert!((a - w / sum).abs() <= 1e-7, "{r:?}");
        }
        assert_eq!(r[1], 0.0);
        // A masked key anywhere leaves the other probabilities bit for bit.
        let keys: Vec<f32> = (0..37)
            .map(|k| ((k * 7919 % 101) as f32 - 50.0) / 9.0)
            .collect();
        let mut plain = keys.clone();
        softmax_rows(&mut plain, 37);
        for at in [0, 5, 8, 17, 37] {
            let mut padded = keys.clone();
            padded.insert(at, f32::NEG_INFINITY);
            softmax_rows(&mut padded, 38);
            assert_eq!(padded.remove(at), 0.0);
            assert_eq!(padded, plain, "padding at {at}");
        }
        let mut all = [f32::NEG_INFINITY; 3];
        softmax_rows(&mut all, 3);
        assert_eq!(all, [0.0; 3]);
        // Rows of a block are softmaxed as if alone.
        let mut block: Vec<f32> = keys
            .iter()
            .chain(&[f32::NEG_INFINITY; 37])
            .copied()
            .collect();
        block.extend(keys.iter().rev());
        softmax_rows(&mut block, 37);
        let mut rev: Vec<f32> = keys.iter().rev().copied().collect();
        softmax_rows(&mut rev, 37);
        assert_eq!(block[..37], plain[..]);
        assert_eq!(block[37..74], [0.0; 37]);
        assert_eq!(block[74..], rev[..]);
    }

    #[test]
    fn the_mask_written_in_the_pass_gives_mask_fill_then_softmax_bit_for_bit() {
        for choice in [DeviceChoice::Flex, DeviceChoice::Ndarray] {
            let device = choice.device().expect("cpu");
            // 840 rows of 70: several rayon pieces, pieces not a multiple of
            // the row blocks; causal tails, scattered flags and whole rows.
            let (b, h, l, k) = (3, 4, 70, 70);
            let scores = Tensor::<4>::random([b, h, l, k], Distribution::Normal(0.0, 3.0), &device);
            let flag = |i: usize| (i * 2_654_435_761).is_multiple_of(7);
            let shapes: [[usize; 4]; 4] = [[b, 1, l, k], [b, h, l, k], [1, 1, l, k], [b, 1, l, 1]];
            for dims in shapes {
                let n: usize = dims.iter().product();
                let flags: Vec<bool> = (0..n)
                    .map(|i| {
                        let (row, key) = (i / dims[3], i % dims[3]);
                        (dims[3] > 1 && key > row % l) || flag(i)
                    })
                    .collect();
                let masked = crate::mask::mask(&flags, dims, &device);
                let filled = scores.clone().mask_fill(masked.clone(), f32::NEG_INFINITY);
                let none = crate::mask::mask(&[false], [1, 1, 1, 1], &device);
                let want = values(masked_softmax_untracked(filled, none));
                let got = values(masked_softmax_untracked(scores.clone(), masked));
                assert_eq!(got.len(), want.len());
                for (i, (g, w)) in got.iter().zip(&want).enumerate() {
                    assert_eq!(g.to_bits(), w.to_bits(), "{choice:?} {dims:?} entry {i}");
                }
            }
        }
    }
}
