//! The pixel detector's training parameters and what one of its steps
//! reports (`fit/detect.rs` trains it).

use crate::fit::schedule::Schedule;

/// The detector's training parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DetectorConfig {
    /// Optimizer steps.
    pub steps: usize,
    /// Down views per step.
    pub batch: usize,
    /// AdamW learning rate (the peak, at the first step).
    pub lr: f64,
    /// The rate at the last step as a fraction of [`DetectorConfig::lr`],
    /// reached by a cosine decay without warm-up ([`crate::Schedule`]);
    /// 1: a constant rate.
    pub final_lr_ratio: f64,
    /// Whether each drawn view is first turned by one of the square's eight
    /// symmetries (quarter turns and mirrors, drawn per view): a down view's
    /// rendering has them all (the camera looks straight down with a square
    /// field of view), so the detector sees each object in every
    /// orientation. `false`: the views as rendered.
    pub flips: bool,
    /// Weight of a landmark pixel's class term against any other pixel's
    /// (landmarks cover about 1 % of a down view).
    pub landmark_weight: f32,
    /// Seed of the view draws.
    pub seed: u64,
    /// Data-parallel parts of each step, each a thread with its own copy of
    /// the detector taking an equal share of the batch (their gradients
    /// summed: the same step up to float rounding). 1: the step in one
    /// piece.
    pub replicas: usize,
}

impl Default for DetectorConfig {
    fn default() -> Self {
        Self {
            steps: 1200,
            batch: 16,
            lr: 3e-3,
            final_lr_ratio: 1.0,
            flips: false,
            landmark_weight: 4.0,
            seed: 0,
            replicas: 1,
        }
    }
}

impl DetectorConfig {
    /// The learning rate of step `step` (0-based): [`DetectorConfig::lr`]
    /// decayed by a cosine to `final_lr_ratio` of it at the last step; a
    /// ratio of 1 gives `lr` itself at every step, bit for bit.
    pub fn step_lr(&self, step: usize) -> f64 {
        if self.final_lr_ratio == 1.0 {
            return self.lr;
        }
        Schedule {
            peak: self.lr,
            warmup: 0,
            total: self.steps.saturating_sub(1),
            min_ratio: self.final_lr_ratio,
        }
        .lr(step)
    }
}

/// What one step reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DetectorLog {
    /// Step index.
    pub step: usize,
    /// Weighted cross-entropy of the pixels' classes (nats).
    pub class: f64,
    /// Cross-entropy of the landmark pixels' colours (nats; 0 in a batch
    /// without one).
    pub colour: f64,
    /// Binary cross-entropy of the pooled pair scores against the cells'
    /// (class, colour) presence labels (present pairs weighted 16), summed
    /// over the pairs, mean over the 17 tokens (nats).
    pub cells: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rate_decays_by_a_cosine_from_the_peak_to_its_last_step_or_stays() {
        let cfg = DetectorConfig {
            steps: 5,
            lr: 2e-3,
            final_lr_ratio: 0.1,
            ..DetectorConfig::default()
        };
        assert_eq!(cfg.step_lr(0), 2e-3);
        // Half way (step 2 of 0..=4): the mean of the peak and the floor.
        assert!((cfg.step_lr(2) - 1.1e-3).abs() < 1e-15);
        assert!((cfg.step_lr(4) - 2e-4).abs() < 1e-15);
        let constant = DetectorConfig {
            final_lr_ratio: 1.0,
            ..cfg
        };
        assert!((0..5).all(|k| constant.step_lr(k) == 2e-3));
    }
}
