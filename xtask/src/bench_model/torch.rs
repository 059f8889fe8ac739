//! The PyTorch reference of `bench-model`: `scripts/bench_model_torch.py`
//! run once, its JSON read, and how burn's rates compare with its.

use std::path::PathBuf;

/// One call's figures: calls per second and the cores it kept busy
/// (process CPU time over wall time; `NaN` if the script did not say).
#[derive(Debug, Clone, Copy)]
pub(super) struct Figure {
    pub(super) per_s: f64,
    pub(super) cores: f64,
}

/// PyTorch's forward and train-step figures and its version.
#[derive(Debug, Clone)]
pub(super) struct Reference {
    pub(super) forward: Figure,
    pub(super) train: Figure,
    pub(super) version: String,
    /// `torch.backends.cpu.get_cpu_capability()`: the SIMD level its
    /// kernels dispatch to (`?` if the script did not say).
    pub(super) capability: String,
}

/// The options the script is run with.
pub(super) struct Call<'a> {
    pub(super) python: &'a str,
    pub(super) preset: &'a str,
    pub(super) batch: usize,
    pub(super) threads: usize,
    pub(super) seconds: f64,
}

/// Runs the script once: its figures, or why there are none.
pub(super) fn reference(call: &Call<'_>) -> Result<Reference, String> {
    if call.python == "none" {
        return Err("skipped (--python none)".into());
    }
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scripts/bench_model_torch.py");
    let out = std::process::Command::new(call.python)
        .arg(&script)
        .args(["--preset", call.preset])
        .args(["--batch", &call.batch.to_string()])
        .args(["--threads", &call.threads.to_string()])
        .args(["--seconds", &call.seconds.to_string()])
        .output()
        .map_err(|e| format!("{}: {e}", call.python))?;
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        let last = err.lines().last().unwrap_or("").to_string();
        return Err(format!("not available ({last})"));
    }
    let v: serde_json::Value =
        serde_json::from_slice(&out.stdout).map_err(|e| format!("bad output: {e}"))?;
    let num = |k: &str| v.get(k).and_then(serde_json::Value::as_f64);
    let cores = |k: &str| num(k).unwrap_or(f64::NAN);
    match (num("forward_per_s"), num("train_steps_per_s")) {
        (Some(f), Some(t)) => Ok(Reference {
            forward: Figure {
                per_s: f,
                cores: cores("forward_cores"),
            },
            train: Figure {
                per_s: t,
                cores: cores("train_cores"),
            },
            version: v["torch"].as_str().unwrap_or("?").to_string(),
            capability: v["cpu_capability"].as_str().unwrap_or("?").to_string(),
        }),
        _ => Err("output lacks forward_per_s / train_steps_per_s".into()),
    }
}

/// The median of `xs` (`NaN` when empty).
pub(super) fn median(mut xs: Vec<f64>) -> f64 {
    xs.sort_by(f64::total_cmp);
    match xs.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => xs[n / 2],
        n => 0.5 * (xs[n / 2 - 1] + xs[n / 2]),
    }
}

/// The median of the rounds' ratios `ours / reference`, with their range
/// when there are several; `-` without a reference.
pub(super) fn ratio_cell(ours: &[f64], reference: &[Option<f64>]) -> String {
    let ratios: Vec<f64> = ours
        .iter()
        .zip(reference)
        .filter_map(|(x, r)| r.map(|r| x / r))
        .collect();
    let (lo, hi) = ratios
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &r| {
            (lo.min(r), hi.max(r))
        });
    match ratios.len() {
        0 => "-".to_string(),
        1 => format!("{:.2}", ratios[0]),
        _ => format!("{:.2} ({lo:.2}-{hi:.2})", median(ratios)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn medians_and_ratio_cells() {
        assert_eq!(median(vec![3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(vec![4.0, 1.0, 2.0, 3.0]), 2.5);
        assert!(median(Vec::new()).is_nan());
        // Each round's ratio against its own reference; a round without one
        // is left out.
        let cell = ratio_cell(
            &[10.0, 12.0, 9.0, 7.0],
            &[Some(10.0), Some(8.0), Some(10.0), None],
        );
        assert_eq!(cell, "1.00 (0.90-1.50)");
        assert_eq!(ratio_cell(&[3.0], &[Some(2.0)]), "1.50");
        assert_eq!(ratio_cell(&[3.0], &[None]), "-");
    }
}
