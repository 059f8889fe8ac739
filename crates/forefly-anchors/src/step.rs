//! Steps between consecutive states, cumulative travelled distance `D_j`, and
//! input validation.
//!
//! Every length in this crate is computed by [`Step::between`], one way, so the
//! offline construction and the online tracker see bit-identical numbers.

use nalgebra::{Point3, Vector3};

use crate::error::{AnchorError, Axis, Result};

/// The displacement from one state to the next, with its Euclidean length in
/// metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Step {
    pub(crate) delta: Vector3<f64>,
    pub(crate) length_m: f64,
}

impl Step {
    /// The step from `from` to `to`; `length_m = sqrt(dx^2 + dy^2 + dz^2)`,
    /// summed in axis order.
    #[inline]
    pub(crate) fn between(from: &Point3<f64>, to: &Point3<f64>) -> Self {
        let delta = to - from;
        let length_m = (delta.x * delta.x + delta.y * delta.y + delta.z * delta.z).sqrt();
        Self { delta, length_m }
    }

    /// The unit direction `v = delta / |delta|` (component-wise division).
    #[inline]
    pub(crate) fn direction(&self) -> Vector3<f64> {
        Vector3::new(
            self.delta.x / self.length_m,
            self.delta.y / self.length_m,
            self.delta.z / self.length_m,
        )
    }
}

/// Fails with [`AnchorError::NonFinite`] if any coordinate of `p` is NaN or
/// infinite.
#[inline]
pub(crate) fn check_finite(index: usize, p: &Point3<f64>) -> Result<()> {
    for (axis, value) in Axis::ALL.into_iter().zip(p.coords.iter().copied()) {
        if !value.is_finite() {
            return Err(AnchorError::NonFinite { index, axis, value });
        }
    }
    Ok(())
}

/// `D_index = D_prev + step`, failing when the sum leaves the finite range.
#[inline]
pub(crate) fn accumulate(index: usize, d_prev_m: f64, step: &Step) -> Result<f64> {
    let d = d_prev_m + step.length_m;
    if d.is_finite() {
        Ok(d)
    } else {
        Err(AnchorError::DistanceOverflow {
            index,
            step_m: step.length_m,
        })
    }
}

/// Cumulative travelled distance `D_j = sum_{k=1..j} |p_k - p_{k-1}|`, in metres,
/// with `D_0 = 0`; one entry per state.
///
/// Errors on an empty trajectory, a non-finite coordinate, or an overflowing
/// distance, naming the state index.
pub fn cumulative_distance(positions: &[Point3<f64>]) -> Result<Vec<f64>> {
    let first = positions.first().ok_or(AnchorError::EmptyTrajectory)?;
    check_finite(0, first)?;
    let mut out = Vec::with_capacity(positions.len());
    out.push(0.0);
    let mut d = 0.0;
    for (i, pair) in positions.windows(2).enumerate() {
        let index = i + 1;
        check_finite(index, &pair[1])?;
        d = accumulate(index, d, &Step::between(&pair[0], &pair[1]))?;
        out.push(d);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cumulative_distance_sums_step_lengths() {
        let p = [
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(3.0, 4.0, 0.0),
            Point3::new(3.0, 4.0, 0.0),
            Point3::new(3.0, 4.0, 12.0),
        ];
        assert_eq!(
            cumulative_distance(&p).expect("valid"),
            vec![0.0, 5.0, 5.0, 17.0]
        );
    }

    #[test]
    fn names_the_bad_index_and_axis() {
        let p = [Point3::new(0.0, 0.0, 0.0), Point3::new(1.0, f64::NAN, 0.0)];
        match cumulative_distance(&p) {
            Err(AnchorError::NonFinite {
                index: 1,
                axis: Axis::Y,
                value,
            }) => {
                assert!(value.is_nan())
            }
            other => panic!("unexpected {other:?}"),
        }
        assert_eq!(cumulative_distance(&[]), Err(AnchorError::EmptyTrajectory));
        let huge = [Point3::new(-1e308, 0.0, 0.0), Point3::new(1e308, 0.0, 0.0)];
        assert!(matches!(
            cumulative_distance(&huge),
            Err(AnchorError::DistanceOverflow { index: 1, .. })
        ));
    }
}
