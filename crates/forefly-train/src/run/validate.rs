//! The domain of every [`RunConfig`] field, checked before a run starts.

use crate::error::{Result, TrainError};
use crate::run::run_config::RunConfig;

impl RunConfig {
    /// Checks every field against its domain.
    pub fn validate(&self) -> Result<()> {
        let bad = |field: &'static str, value: String, reason: &'static str| {
            Err(TrainError::InvalidRun {
                field,
                value,
                reason,
            })
        };
        if self.episodes == 0 {
            return bad("episodes", "0".into(), "at least one demonstration");
        }
        if !(1..=16).contains(&self.replicas) {
            return bad(
                "replicas",
                self.replicas.to_string(),
                "1 to 16 replicas of a training step",
            );
        }
        if self.batch == 0 {
            return bad("batch", "0".into(), "at least one sample per step");
        }
        if self.clearance && !(self.guidance && self.depth) {
            return bad(
                "clearance",
                "true".into(),
                "the clearance entries end the guidance token and are measured from depth: \
                 needs guidance and depth",
            );
        }
        for (field, v) in [
            ("epochs", self.epochs),
            ("dagger_epochs", self.dagger_epochs),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(field, v.to_string(), "a finite number > 0");
            }
        }
        for (field, v) in [("lr", Some(self.lr)), ("dagger_lr", self.dagger_lr)] {
            if let Some(v) = v
                && !(v.is_finite() && v > 0.0)
            {
                return bad(field, v.to_string(), "a finite learning rate > 0");
            }
        }
        if !(self.dagger_max_deviation_m.is_finite() && self.dagger_max_deviation_m > 0.0) {
            return bad(
                "dagger_max_deviation_m",
                self.dagger_max_deviation_m.to_string(),
                "a finite distance > 0",
            );
        }
        for (field, v) in [
            ("dagger_target_margin_m", self.dagger_target_margin_m),
            ("near_from_m", self.near_from_m),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(field, v.to_string(), "a finite distance >= 0");
            }
        }
        if !(self.direction_weight.is_finite() && self.direction_weight >= 0.0) {
            return bad(
                "direction_weight",
                self.direction_weight.to_string(),
                "a finite weight >= 0",
            );
        }
        if !(self.target_probe_weight.is_finite() && self.target_probe_weight >= 0.0) {
            return bad(
                "target_probe_weight",
                self.target_probe_weight.to_string(),
                "a finite weight >= 0",
            );
        }
        if !(self.grounding_weight.is_finite() && self.grounding_weight >= 0.0) {
            return bad(
                "grounding_weight",
                self.grounding_weight.to_string(),
                "a finite weight >= 0",
            );
        }
        if self.detector && self.grounding_weight <= 0.0 {
            return bad(
                "detector",
                "true".into(),
                "the detector feeds the grounding head: set grounding_weight above 0",
            );
        }
        if !(self.colour_weight.is_finite() && self.colour_weight >= 0.0) {
            return bad(
                "colour_weight",
                self.colour_weight.to_string(),
                "a finite weight >= 0",
            );
        }
        if !(self.perturb_deg.is_finite() && self.perturb_deg >= 0.0) {
            return bad(
                "perturb_deg",
                self.perturb_deg.to_string(),
                "a finite angle >= 0",
            );
        }
        if !(self.ema_decay.is_finite() && (0.0..1.0).contains(&self.ema_decay)) {
            return bad(
                "ema_decay",
                self.ema_decay.to_string(),
                "a decay in [0, 1) (0: no average)",
            );
        }
        if !(self.detector_final_lr > 0.0 && self.detector_final_lr <= 1.0) {
            return bad(
                "detector_final_lr",
                self.detector_final_lr.to_string(),
                "a fraction of the first rate in (0, 1] (1: constant)",
            );
        }
        if self.detector_dilations.is_empty() || self.detector_dilations.contains(&0) {
            return bad(
                "detector_dilations",
                format!("{:?}", self.detector_dilations),
                "at least one dilation, each at least 1 pixel",
            );
        }
        if self.detector_hidden == 0 {
            return bad("detector_hidden", "0".into(), "at least 1 unit");
        }
        if self.detector_steps == Some(0) {
            return bad("detector_steps", "0".into(), "at least 1 step (or unset)");
        }
        if self.checkpoint_every == 0 {
            return bad("checkpoint_every", "0".into(), "at least 1 step");
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use forefly_agent::LandingNotice;

    use crate::run::run_config::RunConfig;

    #[test]
    fn out_of_domain_fields_are_named() {
        let c = RunConfig {
            epochs: f64::NAN,
            ..RunConfig::default()
        };
        let e = c.validate().expect_err("NaN epochs");
        assert!(e.to_string().contains("epochs = NaN"), "{e}");
        let c = RunConfig {
            batch: 0,
            ..RunConfig::default()
        };
        assert!(
            c.validate()
                .expect_err("batch 0")
                .to_string()
                .contains("batch")
        );
        for w in [-1.0, f64::INFINITY] {
            let c = RunConfig {
                direction_weight: w,
                ..RunConfig::default()
            };
            let e = c.validate().expect_err("bad weight");
            assert!(e.to_string().contains("direction_weight"), "{e}");
        }
        for m in [-1.0, f64::NAN] {
            let c = RunConfig {
                near_from_m: m,
                ..RunConfig::default()
            };
            let e = c.validate().expect_err("bad distance");
            assert!(e.to_string().contains("near_from_m"), "{e}");
        }
        for d in [1.0, -0.1, f64::NAN] {
            let c = RunConfig {
                ema_decay: d,
                ..RunConfig::default()
            };
            let e = c.validate().expect_err("bad decay");
            assert!(e.to_string().contains("ema_decay"), "{e}");
        }
        // The clearance entries widen the guidance token by eight, and need
        // the token and depth to be measured from.
        let c = RunConfig {
            clearance: true,
            ..RunConfig::default()
        };
        c.validate().expect("clearance with guidance and depth");
        assert_eq!(
            c.model_config().expect("config").guidance_dims,
            LandingNotice::None.dims() + forefly_agent::CLEARANCE_DIMS
        );
        for (guidance, depth) in [(false, true), (true, false)] {
            let c = RunConfig {
                clearance: true,
                guidance,
                depth,
                ..RunConfig::default()
            };
            let e = c.validate().expect_err("nothing to measure or carry it");
            assert!(e.to_string().contains("clearance"), "{e}");
        }
    }
}
