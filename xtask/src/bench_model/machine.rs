//! What bench-model runs on: the CPU, the SIMD level each side's kernels
//! use, and the machine's GEMM rate measured in the same run (issue 20).

use burn::tensor::{Device, Distribution, Tensor};

/// The CPU's model name (`/proc/cpuinfo`), or `unknown CPU`.
pub(crate) fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into())
}

/// The host's widest x86 vector extensions, as they are detected at run
/// time.
pub(crate) fn host_simd() -> String {
    #[cfg(target_arch = "x86_64")]
    {
        let mut f = Vec::new();
        if std::is_x86_feature_detected!("avx512f") {
            f.push("AVX-512F");
        }
        if std::is_x86_feature_detected!("avx2") {
            f.push("AVX2");
        }
        if std::is_x86_feature_detected!("fma") {
            f.push("FMA");
        }
        if f.is_empty() {
            "no AVX".into()
        } else {
            f.join(", ")
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        std::env::consts::ARCH.to_string()
    }
}

/// The level our own kernels (`forefly_model`'s softmax and gathers,
/// through pulp) dispatch to on this host, and the one burn-flex's GEMM
/// (the `gemm` crate) can reach as built.
pub(crate) fn our_simd() -> String {
    #[cfg(target_arch = "x86_64")]
    {
        // The level `forefly_model`'s kernels get from `pulp::Arch::new()`
        // (pulp is built with `x86-v4` in this workspace: V4 where the host
        // has AVX-512 F, BW, CD, DQ and VL).
        let ours = match pulp::Arch::new() {
            pulp::Arch::V4(_) => "AVX-512 (pulp V4)",
            pulp::Arch::V3(_) => "AVX2 + FMA (pulp V3)",
            _ => "scalar (pulp, no AVX2 here)",
        };
        // burn-flex is built with its `x86-v4` feature (the workspace
        // Cargo.toml): gemm takes its AVX-512 kernels where pulp's V4 level
        // (AVX-512 F, BW, CD, DQ, VL) is detected at run time.
        let gemm = if pulp::x86::V4::try_new().is_some() {
            "gemm's AVX-512 kernels (pulp V4, chosen at run time)"
        } else {
            "gemm's AVX2 + FMA kernels (no AVX-512 level V4 on this host)"
        };
        format!("our kernels {ours}; burn-flex matmul {gemm}")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        "our kernels and burn-flex's gemm at their portable level".into()
    }
}

/// Side of the square f32 matrices of the GEMM rate.
pub(crate) const GEMM_SIDE: usize = 1024;

/// One `n x n` times `n x n` f32 product on `device` through burn's matmul
/// (on flex: the `gemm` crate, on every core), and its FLOPs: the parent
/// times it with the same loop as every other rate (`bench_model::rate`).
pub(crate) fn gemm_product(device: &Device, n: usize) -> (f64, impl FnMut() + use<>) {
    let a = Tensor::<2>::random([n, n], Distribution::Normal(0.0, 1.0), device);
    let b = Tensor::<2>::random([n, n], Distribution::Normal(0.0, 1.0), device);
    let product = move || {
        let c = a.clone().matmul(b.clone());
        // Read one value back so that the product is computed.
        let _: f32 = c.slice([0..1, 0..1]).into_scalar();
    };
    (2.0 * (n as f64).powi(3), product)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Instant;

    #[test]
    fn names_the_machine_and_measures_a_positive_rate() {
        assert!(!cpu_model().is_empty());
        assert!(!host_simd().is_empty());
        assert!(our_simd().contains("burn-flex"));
        let (flops, mut product) = gemm_product(&Device::flex(), 64);
        assert_eq!(flops, 2.0 * 64f64.powi(3));
        let start = Instant::now();
        product();
        let rate = flops / start.elapsed().as_secs_f64() / 1e9;
        assert!(rate.is_finite() && rate > 0.0, "{rate}");
    }
}
