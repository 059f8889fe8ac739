//! The learning rate as a pure function of the step: linear warm-up, then a
//! cosine decay to `min_ratio * peak`. A function rather than burn's stateful
//! schedulers so a resumed run needs no scheduler state to match the
//! uninterrupted one step for step.

/// Warm-up + cosine schedule over `total` steps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Schedule {
    /// Peak learning rate.
    pub peak: f64,
    /// Linear warm-up steps (from `peak / warmup` to `peak`).
    pub warmup: usize,
    /// Steps of the whole stage.
    pub total: usize,
    /// Final rate as a fraction of the peak.
    pub min_ratio: f64,
}

impl Schedule {
    /// The rate of step `k` (0-based).
    pub fn lr(&self, k: usize) -> f64 {
        if k < self.warmup {
            return self.peak * (k + 1) as f64 / self.warmup as f64;
        }
        let span = self.total.saturating_sub(self.warmup).max(1);
        let x = ((k - self.warmup) as f64 / span as f64).min(1.0);
        let cos = 0.5 * (1.0 + (std::f64::consts::PI * x).cos());
        self.peak * (self.min_ratio + (1.0 - self.min_ratio) * cos)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn warms_up_linearly_then_decays_by_a_cosine() {
        let s = Schedule {
            peak: 1.0,
            warmup: 4,
            total: 14,
            min_ratio: 0.1,
        };
        assert_eq!(s.lr(0), 0.25);
        assert_eq!(s.lr(3), 1.0);
        assert_eq!(s.lr(4), 1.0);
        assert!((s.lr(9) - 0.55).abs() < 1e-12);
        assert!((s.lr(14) - 0.1).abs() < 1e-12);
        assert!((s.lr(100) - 0.1).abs() < 1e-12);
        let no_warmup = Schedule { warmup: 0, ..s };
        assert_eq!(no_warmup.lr(0), 1.0);
    }
}
