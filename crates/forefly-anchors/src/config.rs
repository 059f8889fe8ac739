//! Anchor construction parameters (the paper's tau_p, tau_g), validated once.

use crate::error::{AnchorError, Result};

/// Parameters of the route-critical anchor construction (appendix A.1).
///
/// The paper uses `tau_p = 20 deg` and `tau_g = 30 m` in all experiments; those
/// are the defaults.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AnchorConfig {
    /// Turning-angle threshold `tau_p`, in degrees; a state whose turning angle
    /// is `>= tau_p` is a turning anchor. Must lie in `(0, 180]`.
    pub turn_threshold_deg: f64,
    /// Coverage spacing `tau_g`, in metres of travelled distance. Must be `> 0`.
    pub coverage_spacing_m: f64,
    /// The turning angle at a state is defined only when both adjacent
    /// displacements are strictly longer than this, in metres (`>= 0`). The
    /// default `0` means "both displacements are nonzero", as in Algorithm 1.
    pub min_displacement_m: f64,
}

impl Default for AnchorConfig {
    fn default() -> Self {
        Self {
            turn_threshold_deg: 20.0,
            coverage_spacing_m: 30.0,
            min_displacement_m: 0.0,
        }
    }
}

impl AnchorConfig {
    /// A config with the given `tau_p` (degrees) and `tau_g` (metres).
    pub fn new(turn_threshold_deg: f64, coverage_spacing_m: f64) -> Self {
        Self {
            turn_threshold_deg,
            coverage_spacing_m,
            ..Self::default()
        }
    }

    /// Checks every field, naming the first one that is out of its domain.
    pub fn validate(&self) -> Result<()> {
        self.resolve().map(|_| ())
    }

    /// Validates and converts to internal units (degrees become radians here,
    /// and nowhere else).
    pub(crate) fn resolve(&self) -> Result<Thresholds> {
        let t = self.turn_threshold_deg;
        if !(t.is_finite() && t > 0.0 && t <= 180.0) {
            return Err(AnchorError::InvalidConfig {
                field: "turn_threshold_deg",
                value: t,
                reason: "must be finite and in (0, 180]",
            });
        }
        let g = self.coverage_spacing_m;
        if !(g.is_finite() && g > 0.0) {
            return Err(AnchorError::InvalidConfig {
                field: "coverage_spacing_m",
                value: g,
                reason: "must be finite and > 0",
            });
        }
        let m = self.min_displacement_m;
        if !(m.is_finite() && m >= 0.0) {
            return Err(AnchorError::InvalidConfig {
                field: "min_displacement_m",
                value: m,
                reason: "must be finite and >= 0",
            });
        }
        Ok(Thresholds {
            turn_threshold_rad: t.to_radians(),
            coverage_spacing_m: g,
            min_displacement_m: m,
        })
    }
}

/// Validated parameters in the units the algorithms use.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Thresholds {
    /// `tau_p` in radians.
    pub(crate) turn_threshold_rad: f64,
    /// `tau_g` in metres.
    pub(crate) coverage_spacing_m: f64,
    /// Minimum displacement for a defined turning angle, in metres.
    pub(crate) min_displacement_m: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_papers() {
        let c = AnchorConfig::default();
        assert_eq!(c.turn_threshold_deg, 20.0);
        assert_eq!(c.coverage_spacing_m, 30.0);
        assert_eq!(c.min_displacement_m, 0.0);
        let r = c.resolve().expect("default config is valid");
        assert_eq!(r.turn_threshold_rad, 20.0_f64.to_radians());
    }

    #[test]
    fn rejects_out_of_domain_fields() {
        for (cfg, field) in [
            (AnchorConfig::new(0.0, 30.0), "turn_threshold_deg"),
            (AnchorConfig::new(180.5, 30.0), "turn_threshold_deg"),
            (AnchorConfig::new(f64::NAN, 30.0), "turn_threshold_deg"),
            (AnchorConfig::new(20.0, 0.0), "coverage_spacing_m"),
            (AnchorConfig::new(20.0, f64::INFINITY), "coverage_spacing_m"),
            (
                AnchorConfig {
                    min_displacement_m: -1.0,
                    ..AnchorConfig::default()
                },
                "min_displacement_m",
            ),
        ] {
            match cfg.validate() {
                Err(AnchorError::InvalidConfig { field: f, .. }) => assert_eq!(f, field),
                other => panic!("expected InvalidConfig for {field}, got {other:?}"),
            }
        }
        assert!(AnchorConfig::new(180.0, 1e-3).validate().is_ok());
    }
}
