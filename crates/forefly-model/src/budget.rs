//! Size bounds of model configurations (docs/limits.md): every dimension
//! has a fixed upper bound, and the parameters a configuration implies
//! must fit in what this process may allocate, both checked before the
//! first tensor is built, so a ten-byte change to a `config.json` is a
//! typed error instead of an aborted allocation.

use crate::error::{ModelError, Result};

/// Bytes of one f32 parameter.
const F32: u128 = 4;

/// The fixed bound of each model dimension, by field name. Larger than
/// any Llama published (LLaMA-2-70B: d 8192, 80 layers, vocabulary 32000;
/// Llama-3: vocabulary 128256, 131072 positions).
pub(crate) const DIMENSION_BOUNDS: [(&str, usize); 18] = [
    ("vocab_size", 1 << 21),
    ("d_model", 1 << 16),
    ("n_layers", 1024),
    ("n_heads", 1024),
    ("n_kv_heads", 1024),
    ("d_ff", 1 << 18),
    ("head_dim", 4096),
    ("max_seq_len", 1 << 20),
    ("trajectory_points", 4096),
    ("n_foresight", 1024),
    ("n_action_queries", 1024),
    ("guidance_dims", 4096),
    ("visual.channels", 64),
    ("visual.image_size", 4096),
    ("visual.d_vit", 1 << 16),
    ("visual.n_layers", 1024),
    ("visual.n_heads", 1024),
    ("visual.n_views", 64),
];

/// Checks `value` of `field` against its [`DIMENSION_BOUNDS`] entry.
pub(crate) fn check_dimension(field: &str, value: usize) -> Result<()> {
    let bound = DIMENSION_BOUNDS
        .iter()
        .find(|(f, _)| *f == field)
        .map_or(usize::MAX, |(_, b)| *b);
    if value > bound {
        return Err(ModelError::InvalidConfig {
            field: field.into(),
            reason: format!("{value} exceeds the bound of {bound} (docs/limits.md)"),
        });
    }
    Ok(())
}

/// Bytes of `params` f32 values.
pub(crate) fn f32_bytes(params: u128) -> u128 {
    params.saturating_mul(F32)
}

/// Refuses `bytes` (what building `what` allocates) when it exceeds
/// [`forefly_metrics::memory_budget`]; passes where the budget is unknown.
pub(crate) fn check_fits(what: &str, bytes: u128) -> Result<()> {
    match forefly_metrics::memory_budget() {
        Some(budget) if bytes > u128::from(budget) => Err(ModelError::TooLarge {
            what: what.into(),
            bytes,
            budget: budget.into(),
            bound: "this process may allocate now (available memory, less what ulimit -v \
                    leaves); this configuration cannot be built on this machine",
        }),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dimensions_past_their_bound_are_named() {
        assert!(check_dimension("n_layers", 1024).is_ok());
        let err = check_dimension("n_layers", 1_000_000_000).expect_err("too many");
        assert_eq!(
            err.to_string(),
            "invalid config: n_layers: 1000000000 exceeds the bound of 1024 (docs/limits.md)"
        );
    }

    #[test]
    fn more_than_the_budget_is_refused() {
        assert!(check_fits("tiny", 1 << 20).is_ok());
        if forefly_metrics::memory_budget().is_some() {
            let err = check_fits("huge", u128::MAX).expect_err("too large");
            assert!(err.to_string().starts_with("huge: needs about"), "{err}");
        }
    }
}
