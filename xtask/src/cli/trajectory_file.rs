//! Reads `{"positions": [[x, y, z], ...]}` (metres) with errors naming the
//! file and the offending field.

use std::path::Path;

use anyhow::{Context, Result, bail};
use forefly_anchors::{AnchorConfig, Point3};
use serde_json::Value;

/// The anchor options shared by `anchors` and `memory-trace`.
#[derive(clap::Args, Debug, Clone)]
pub(crate) struct AnchorArgs {
    /// Turning-angle threshold tau_p, degrees.
    #[arg(long, default_value_t = 20.0)]
    pub(crate) turn_threshold_deg: f64,
    /// Coverage spacing tau_g, metres.
    #[arg(long, default_value_t = 30.0)]
    pub(crate) coverage_spacing: f64,
    /// A turn needs both adjacent steps longer than this, metres.
    #[arg(long, default_value_t = 0.0)]
    pub(crate) min_displacement: f64,
}

impl AnchorArgs {
    pub(crate) fn config(&self) -> Result<AnchorConfig> {
        let cfg = AnchorConfig {
            turn_threshold_deg: self.turn_threshold_deg,
            coverage_spacing_m: self.coverage_spacing,
            min_displacement_m: self.min_displacement,
        };
        cfg.validate()?;
        Ok(cfg)
    }
}

pub(crate) fn read_positions(path: &Path) -> Result<Vec<Point3<f64>>> {
    let text = forefly_metrics::read_regular_text(path)
        .with_context(|| format!("reading {}", path.display()))?;
    parse_positions(&text).with_context(|| format!("in {}", path.display()))
}

pub(crate) fn parse_positions(text: &str) -> Result<Vec<Point3<f64>>> {
    let v: Value = forefly_metrics::parse_json_strict(text).context("invalid JSON")?;
    let Some(list) = v.get("positions") else {
        bail!("missing field `positions` (expected {{\"positions\": [[x, y, z], ...]}})");
    };
    let Some(list) = list.as_array() else {
        bail!("field `positions`: expected a list of [x, y, z]");
    };
    if list.is_empty() {
        bail!("field `positions`: empty trajectory, at least one position is required");
    }
    list.iter()
        .enumerate()
        .map(|(i, p)| {
            let coords = p
                .as_array()
                .filter(|c| c.len() == 3)
                .with_context(|| format!("positions[{i}]: expected [x, y, z]"))?;
            let mut c = [0.0; 3];
            for (k, (slot, x)) in c.iter_mut().zip(coords).enumerate() {
                *slot = x.as_f64().filter(|f| f.is_finite()).with_context(|| {
                    format!("positions[{i}][{k}]: expected a finite number, got {x}")
                })?;
            }
            Ok(Point3::new(c[0], c[1], c[2]))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_names_bad_fields() {
        let p = parse_positions(r#"{"positions": [[0, 0, 0], [1.5, 2, -3]]}"#).expect("valid");
        assert_eq!(p[1], Point3::new(1.5, 2.0, -3.0));
        for (text, needle) in [
            (
                r#"{"positions": [[0, 0, 0], [1, "a", 0]]}"#,
                "positions[1][1]",
            ),
            (r#"{"positions": [[0, 0]]}"#, "positions[0]"),
            (r#"{"positions": []}"#, "empty"),
            (r#"{"points": []}"#, "missing field `positions`"),
            ("[1,", "invalid JSON"),
            (
                r#"{"positions": [[0, 0, 0]], "positions": [[1, 1, 1]]}"#,
                "duplicate key `positions`",
            ),
        ] {
            let err = format!("{:#}", parse_positions(text).expect_err("must fail"));
            assert!(err.contains(needle), "{err:?} lacks {needle:?}");
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::test_runner::Config {
            cases: forefly_testkit::fuzz::CASES,
            failure_persistence: None,
            ..proptest::test_runner::Config::default()
        })]

        /// Arbitrary bytes and mutations of the shipped example never panic
        /// or allocate past the bound; what parses is finite and non-empty.
        #[test]
        fn fuzzed_trajectory_files(bytes in forefly_testkit::fuzz::hostile(
            include_bytes!("../../../datasets/examples/city_flight.json").to_vec()
        )) {
            use forefly_testkit::fuzz::{ALLOCATION_BOUND, largest_allocation};
            let text = String::from_utf8_lossy(&bytes);
            let (parsed, peak) = largest_allocation(|| parse_positions(&text));
            proptest::prop_assert!(peak <= ALLOCATION_BOUND, "{peak} bytes");
            if let Ok(p) = parsed {
                proptest::prop_assert!(!p.is_empty());
                proptest::prop_assert!(p.iter().all(|q| q.coords.iter().all(|c| c.is_finite())));
            }
        }
    }
}
