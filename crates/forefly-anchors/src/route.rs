//! The offline route-critical anchor set `A` and the adaptive future target
//! `kappa_t` of a demonstration (appendix A.1, eqs. for `E`, `A`, `a_t^+`).
//!
//! ```text
//! E      = {0, T-1} ∪ {i : alpha_i >= tau_p}          (0-based)
//! A      = sort(E ∪ {j*_m for every consecutive pair of E})
//! a_t^+  = min{a in A : a > t},   kappa_t = a_t^+ - t,   t < T-1
//! ```
//! One pass over the positions computes every step once (length for `D_j`,
//! direction for `alpha_i`), then one pass per event pair places the coverage
//! anchors: `O(T + M)` time for `M` coverage multiples, `O(T)` memory.

use nalgebra::Point3;

use crate::config::AnchorConfig;
use crate::coverage::coverage_anchors_between;
use crate::error::{AnchorError, Result};
use crate::step::{Step, accumulate, check_finite};
use crate::turning::is_turn;

/// The route-critical anchors of one complete trajectory of `T` states.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RouteAnchors {
    len: usize,
    turns: Vec<usize>,
    events: Vec<usize>,
    coverage: Vec<usize>,
    anchors: Vec<usize>,
}

impl RouteAnchors {
    /// Number of states `T` of the trajectory.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Always `false`: an empty trajectory is an error, not a value.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Turning anchors `{i : alpha_i >= tau_p}`, sorted.
    pub fn turns(&self) -> &[usize] {
        &self.turns
    }

    /// Event anchors `E = {0, T-1} ∪ turns`, sorted.
    pub fn events(&self) -> &[usize] {
        &self.events
    }

    /// Distance-coverage anchors `{j*_m}`, sorted; each lies strictly between two
    /// consecutive events, so none is an event.
    pub fn coverage(&self) -> &[usize] {
        &self.coverage
    }

    /// The anchor set `A = sort(E ∪ coverage)`.
    pub fn anchors(&self) -> &[usize] {
        &self.anchors
    }

    /// `a_t^+ = min{a in A : a > t}` (eq. `supp_next_anchor`); `None` for the
    /// last state and beyond.
    pub fn next_anchor(&self, t: usize) -> Option<usize> {
        let i = self.anchors.partition_point(|&a| a <= t);
        self.anchors.get(i).copied()
    }

    /// `kappa_t = a_t^+ - t`; `None` for the last state and beyond.
    pub fn kappa(&self, t: usize) -> Option<usize> {
        self.next_anchor(t).map(|a| a - t)
    }

    /// `a_t^+` for every state `t` in `0..T`, in one sweep.
    pub fn next_anchors(&self) -> Vec<Option<usize>> {
        let mut out = Vec::with_capacity(self.len);
        let mut next = self.anchors.iter().copied().peekable();
        for t in 0..self.len {
            while next.next_if(|&a| a <= t).is_some() {}
            out.push(next.peek().copied());
        }
        out
    }

    /// `kappa_t` for every state `t` in `0..T`.
    pub fn kappas(&self) -> Vec<Option<usize>> {
        self.next_anchors()
            .into_iter()
            .enumerate()
            .map(|(t, a)| a.map(|a| a - t))
            .collect()
    }
}

/// Builds the route-critical anchors of a complete trajectory (positions in
/// metres, one per state).
///
/// Errors: [`AnchorError::EmptyTrajectory`], [`AnchorError::NonFinite`] and
/// [`AnchorError::DistanceOverflow`] naming the state index, and
/// [`AnchorError::InvalidConfig`].
pub fn route_anchors(positions: &[Point3<f64>], config: &AnchorConfig) -> Result<RouteAnchors> {
    let th = config.resolve()?;
    let first = positions.first().ok_or(AnchorError::EmptyTrajectory)?;
    check_finite(0, first)?;
    let len = positions.len();

    let mut d = Vec::with_capacity(len);
    d.push(0.0);
    let mut turns = Vec::new();
    let mut prev_step: Option<Step> = None;
    for (i, pair) in positions.windows(2).enumerate() {
        let index = i + 1;
        check_finite(index, &pair[1])?;
        let step = Step::between(&pair[0], &pair[1]);
        d.push(accumulate(index, d[i], &step)?);
        if let Some(into) = &prev_step
            && is_turn(into, &step, &th)
        {
            turns.push(i);
        }
        prev_step = Some(step);
    }

    let mut events = Vec::with_capacity(turns.len() + 2);
    events.push(0);
    events.extend_from_slice(&turns);
    if len > 1 {
        events.push(len - 1);
    }

    let mut coverage = Vec::new();
    for pair in events.windows(2) {
        coverage_anchors_between(&d, pair[0], pair[1], th.coverage_spacing_m, &mut coverage);
    }

    let mut anchors = Vec::with_capacity(events.len() + coverage.len());
    let (mut e, mut c) = (events.iter().peekable(), coverage.iter().peekable());
    // Merge of two sorted, disjoint lists.
    loop {
        let next = match (e.peek(), c.peek()) {
            (Some(&&a), Some(&&b)) if a < b => e.next(),
            (Some(_), Some(_)) => c.next(),
            (Some(_), None) => e.next(),
            (None, Some(_)) => c.next(),
            (None, None) => break,
        };
        anchors.extend(next.copied());
    }

    Ok(RouteAnchors {
        len,
        turns,
        events,
        coverage,
        anchors,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pts(xy: &[(f64, f64)]) -> Vec<Point3<f64>> {
        xy.iter().map(|&(x, y)| Point3::new(x, y, 0.0)).collect()
    }

    #[test]
    fn l_shaped_route() {
        // 0..=40 east in 10 m steps, then 40 north: a turn at state 4.
        let p = pts(&[
            (0.0, 0.0),
            (10.0, 0.0),
            (20.0, 0.0),
            (30.0, 0.0),
            (40.0, 0.0),
            (40.0, 10.0),
            (40.0, 20.0),
            (40.0, 30.0),
            (40.0, 40.0),
        ]);
        let r = route_anchors(&p, &AnchorConfig::default()).expect("valid");
        assert_eq!(r.turns(), &[4]);
        assert_eq!(r.events(), &[0, 4, 8]);
        assert_eq!(r.coverage(), &[3, 7]);
        assert_eq!(r.anchors(), &[0, 3, 4, 7, 8]);
        assert_eq!(
            r.next_anchors(),
            vec![
                Some(3),
                Some(3),
                Some(3),
                Some(4),
                Some(7),
                Some(7),
                Some(7),
                Some(8),
                None
            ]
        );
        assert_eq!(
            r.kappas(),
            vec![
                Some(3),
                Some(2),
                Some(1),
                Some(1),
                Some(3),
                Some(2),
                Some(1),
                Some(1),
                None
            ]
        );
        for t in 0..p.len() {
            assert_eq!(r.next_anchor(t), r.next_anchors()[t]);
        }
    }

    #[test]
    fn one_and_two_states() {
        let one = route_anchors(&pts(&[(1.0, 2.0)]), &AnchorConfig::default()).expect("valid");
        assert_eq!(one.anchors(), &[0]);
        assert_eq!(one.events(), &[0]);
        assert_eq!(one.next_anchors(), vec![None]);
        let two = route_anchors(&pts(&[(0.0, 0.0), (100.0, 0.0)]), &AnchorConfig::default())
            .expect("valid");
        assert_eq!(two.anchors(), &[0, 1]);
        assert_eq!(two.kappas(), vec![Some(1), None]);
    }

    #[test]
    fn all_hover_has_only_endpoints() {
        let p = vec![Point3::new(5.0, 5.0, 5.0); 7];
        let r = route_anchors(&p, &AnchorConfig::default()).expect("valid");
        assert!(r.turns().is_empty());
        assert_eq!(r.anchors(), &[0, 6]);
    }

    #[test]
    fn errors_name_the_index() {
        let mut p = pts(&[(0.0, 0.0), (1.0, 0.0), (2.0, 0.0)]);
        p[2].z = f64::INFINITY;
        assert!(matches!(
            route_anchors(&p, &AnchorConfig::default()),
            Err(AnchorError::NonFinite { index: 2, .. })
        ));
        assert_eq!(
            route_anchors(&[], &AnchorConfig::default()),
            Err(AnchorError::EmptyTrajectory)
        );
        assert!(matches!(
            route_anchors(&pts(&[(0.0, 0.0)]), &AnchorConfig::new(20.0, -1.0)),
            Err(AnchorError::InvalidConfig {
                field: "coverage_spacing_m",
                ..
            })
        ));
    }
}
