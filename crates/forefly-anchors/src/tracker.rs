//! The online anchor tracker of Algorithm 1: anchors of the executed prefix,
//! one position at a time, with no look-ahead.
//!
//! After state `t` is pushed (0-based; Algorithm 1 counts from 1):
//! ```text
//! E    <- E ∪ {t-1}            if t >= 2 and alpha_{t-1} >= tau_p   (lines 9-15)
//! B_t   = sort(E ∪ {t})                                            (line 16)
//! A_t   = E ∪ {j*_m of every consecutive pair of B_t}              (lines 16-21)
//! ```
//! `t` is a temporary coverage boundary, never an anchor itself (except `t = 0`).
//!
//! # Incremental form
//! Every pair of `B_t` except the last, `(u, t)` with `u = max E`, is a pair of
//! confirmed events whose coverage anchors never change again, so they are
//! *settled*. In the open pair `(u, t)` a multiple `m tau_g` is settled as soon
//! as some interior state reaches it (`s(u, j) >= m tau_g`): later states lie
//! farther along the route and cannot be strictly closer, and ties go to the
//! earlier state. The multiples beyond the last interior state `t-1` but below
//! `s(u, t)` are *provisional*: they all choose the first state of the run of
//! interior states that share `t-1`'s distance (a hover keeps the earliest
//! state), and they settle at the next push, when `t` becomes interior. When a
//! turn at `t-1` is confirmed, the open pair closes as `(u, t-1)`, whose
//! anchors are exactly those computed at the previous push.
//!
//! So a push costs `O(1)` plus `O(1)` per coverage multiple it settles, and
//! the tracker keeps `O(|A_t|)` indices (the anchor list itself) and no
//! positions or distances of the past beyond two runs.
//!
//! The result equals [`crate::route_anchors`] on the prefix with `t` added as
//! the final state: `A_{T-1} ∪ {T-1}` is the offline anchor set. (The one
//! theoretical exception: two distinct distances whose rounded differences to
//! a multiple coincide, which needs steps shorter than about `1e-15` times the
//! travelled distance; the offline construction resolves those exactly.)

use nalgebra::Point3;

use crate::config::{AnchorConfig, Thresholds};
use crate::error::Result;
use crate::step::{Step, accumulate, check_finite};
use crate::turning::is_turn;

/// Online tracker of the memory anchor set `A_t` (Algorithm 1).
///
/// Cloning forks the tracker (for what-if rollouts, say); a clone keeps the
/// original's spare capacity, so its next push does not reallocate the
/// `O(|A_t|)` anchor list.
#[derive(Debug)]
pub struct AnchorTracker {
    th: Thresholds,
    /// Number of states pushed; the current state is `len - 1`.
    len: usize,
    last_position: Point3<f64>,
    /// Step into the current state (none before state 1).
    last_step: Option<Step>,
    /// `D_t` of the current state, metres.
    d_last_m: f64,
    turns: Vec<usize>,
    /// Settled anchors of `A_t`, sorted.
    settled: Vec<usize>,
    open: OpenPair,
}

/// A maximal run of consecutive interior states sharing one `s(u, j)`.
#[derive(Debug, Clone, Copy)]
struct Run {
    start: usize,
    s_m: f64,
}

/// The last pair `(u, t)` of `B_t`.
#[derive(Debug, Clone)]
struct OpenPair {
    u: usize,
    d_u_m: f64,
    /// The first multiple `m` not yet settled.
    next_m: u64,
    /// The run holding the last interior state `t - 1`, and the one before it.
    last_run: Option<Run>,
    prev_run: Option<Run>,
    /// The state chosen by the provisional multiples, if any.
    provisional: Option<usize>,
}

impl OpenPair {
    fn new(u: usize, d_u_m: f64) -> Self {
        Self {
            u,
            d_u_m,
            next_m: 1,
            last_run: None,
            prev_run: None,
            provisional: None,
        }
    }

    /// State `t` arrived without closing the pair: `t - 1` becomes interior.
    fn extend(
        &mut self,
        t: usize,
        d_l_m: f64,
        d_t_m: f64,
        spacing_m: f64,
        settled: &mut Vec<usize>,
    ) {
        self.provisional = None;
        let l = t - 1;
        if l == self.u {
            return; // (u, u + 1) has no interior state and no coverage.
        }
        let s_l = d_l_m - self.d_u_m;
        let last = match self.last_run {
            Some(run) if run.s_m == s_l => run,
            _ => {
                let run = Run { start: l, s_m: s_l };
                self.prev_run = self.last_run.replace(run);
                run
            }
        };
        let s_t = d_t_m - self.d_u_m;
        loop {
            let target = self.next_m as f64 * spacing_m;
            if target >= s_t {
                break;
            }
            if target > last.s_m {
                self.provisional = Some(last.start);
                break;
            }
            // Every earlier interior state lies below `target` (else this
            // multiple would have settled before), so the candidates are the
            // first state of `last` and the first state of the run before it.
            let j = match self.prev_run {
                Some(below) if (below.s_m - target).abs() <= (last.s_m - target).abs() => {
                    below.start
                }
                _ => last.start,
            };
            push_unique(settled, j);
            self.next_m += 1;
        }
    }

    /// The first state of the run that the current state `t` would join.
    fn tied_run_start(&self, t: usize, d_t_m: f64) -> Option<usize> {
        let run = self.last_run?;
        (t > self.u + 1 && d_t_m - self.d_u_m == run.s_m).then_some(run.start)
    }
}

impl Clone for AnchorTracker {
    fn clone(&self) -> Self {
        Self {
            th: self.th,
            len: self.len,
            last_position: self.last_position,
            last_step: self.last_step,
            d_last_m: self.d_last_m,
            turns: clone_with_capacity(&self.turns),
            settled: clone_with_capacity(&self.settled),
            open: self.open.clone(),
        }
    }
}

fn clone_with_capacity(v: &Vec<usize>) -> Vec<usize> {
    let mut out = Vec::with_capacity(v.capacity());
    out.extend_from_slice(v);
    out
}

fn push_unique(v: &mut Vec<usize>, j: usize) {
    if v.last() != Some(&j) {
        v.push(j);
    }
}

impl AnchorTracker {
    /// A tracker with no state yet; validates `config`.
    pub fn new(config: &AnchorConfig) -> Result<Self> {
        Ok(Self {
            th: config.resolve()?,
            len: 0,
            last_position: Point3::origin(),
            last_step: None,
            d_last_m: 0.0,
            turns: Vec::new(),
            settled: Vec::new(),
            open: OpenPair::new(0, 0.0),
        })
    }

    /// Observes the next position (metres) and updates `A_t`.
    ///
    /// On error (a non-finite coordinate, an overflowing distance) the tracker
    /// is unchanged and the error names the state index the position would
    /// have had.
    pub fn push(&mut self, position: Point3<f64>) -> Result<()> {
        let t = self.len;
        check_finite(t, &position)?;
        if t == 0 {
            self.settled.push(0);
            self.last_position = position;
            self.len = 1;
            return Ok(());
        }
        let step = Step::between(&self.last_position, &position);
        let d_t_m = accumulate(t, self.d_last_m, &step)?;

        let turn = match &self.last_step {
            Some(into) => is_turn(into, &step, &self.th),
            None => false,
        };
        if turn {
            let l = t - 1;
            if let Some(j) = self.open.provisional {
                push_unique(&mut self.settled, j);
            }
            self.settled.push(l);
            self.turns.push(l);
            self.open = OpenPair::new(l, self.d_last_m);
        } else {
            self.open.extend(
                t,
                self.d_last_m,
                d_t_m,
                self.th.coverage_spacing_m,
                &mut self.settled,
            );
        }
        self.last_position = position;
        self.last_step = Some(step);
        self.d_last_m = d_t_m;
        self.len += 1;
        Ok(())
    }

    /// Number of states pushed so far.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether no state has been pushed yet.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The current state index `t`, if any.
    pub fn current(&self) -> Option<usize> {
        self.len.checked_sub(1)
    }

    /// Cumulative travelled distance `D_t` of the current state, metres.
    pub fn travelled_m(&self) -> f64 {
        self.d_last_m
    }

    /// Turns confirmed so far (all `<= t - 1`), sorted.
    pub fn turns(&self) -> &[usize] {
        &self.turns
    }

    /// Confirmed event anchors `E = {0} ∪ turns` (empty before the first push).
    pub fn events(&self) -> impl Iterator<Item = usize> + '_ {
        (self.len > 0)
            .then_some(0)
            .into_iter()
            .chain(self.turns.iter().copied())
    }

    /// The memory anchor set `A_t` of Algorithm 1 (line 22).
    pub fn memory_anchors(&self) -> MemoryAnchors<'_> {
        let provisional = self
            .open
            .provisional
            .filter(|&j| self.settled.last() != Some(&j));
        MemoryAnchors {
            settled: &self.settled,
            provisional,
        }
    }

    /// States outside `A_t` that may still enter a later `A_t'`: the current
    /// state, and the first state of its hovering run when `t` has not moved
    /// since that state (ties go to the earliest state). Any state that is
    /// neither here nor in `A_t` can never become an anchor again, so a memory
    /// may drop its features.
    pub fn candidates(&self) -> impl Iterator<Item = usize> + '_ {
        let anchors = self.memory_anchors();
        let t = self.current();
        let tied = t.and_then(|t| self.open.tied_run_start(t, self.d_last_m));
        tied.into_iter()
            .chain(t)
            .filter(move |&j| !anchors.contains(j))
    }
}

/// A view of `A_t`: settled anchors, which stay in every later `A_t'`, and at
/// most one provisional anchor, larger than all settled ones, which the next
/// push may replace.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MemoryAnchors<'a> {
    settled: &'a [usize],
    provisional: Option<usize>,
}

impl<'a> MemoryAnchors<'a> {
    /// Anchors that no later push removes, sorted.
    pub fn settled(&self) -> &'a [usize] {
        self.settled
    }

    /// The anchor that the next push may replace.
    pub fn provisional(&self) -> Option<usize> {
        self.provisional
    }

    /// `|A_t|`.
    pub fn len(&self) -> usize {
        self.settled.len() + usize::from(self.provisional.is_some())
    }

    /// Whether `A_t` is empty (only before the first push).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Whether state `j` is in `A_t`.
    pub fn contains(&self, j: usize) -> bool {
        self.provisional == Some(j) || self.settled.binary_search(&j).is_ok()
    }

    /// The anchors in increasing order.
    pub fn iter(&self) -> impl Iterator<Item = usize> + 'a {
        self.settled.iter().copied().chain(self.provisional)
    }

    /// The anchors as a vector, in increasing order.
    pub fn to_vec(&self) -> Vec<usize> {
        self.iter().collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::AnchorError;

    fn track(xy: &[(f64, f64)], cfg: &AnchorConfig) -> Vec<Vec<usize>> {
        let mut tr = AnchorTracker::new(cfg).expect("valid config");
        xy.iter()
            .map(|&(x, y)| {
                tr.push(Point3::new(x, y, 0.0)).expect("finite");
                tr.memory_anchors().to_vec()
            })
            .collect()
    }

    #[test]
    fn provisional_anchor_moves_then_settles() {
        // Along x: 0, 10, 40, 45, 100 (tau_g = 30).
        let steps = track(
            &[
                (0.0, 0.0),
                (10.0, 0.0),
                (40.0, 0.0),
                (45.0, 0.0),
                (100.0, 0.0),
            ],
            &AnchorConfig::default(),
        );
        assert_eq!(steps[0], vec![0]);
        assert_eq!(steps[1], vec![0]); // pair (0, 1) has no interior
        assert_eq!(steps[2], vec![0, 1]); // 30 m provisionally at state 1 (10 m)
        assert_eq!(steps[3], vec![0, 2]); // state 2 (40 m) is closer to 30 m
        // 60 m: state 2 (40) vs 3 (45)? 45 is interior only at t = 4: provisional 3,
        // and 90 m is provisional too -> {2, 3}.
        assert_eq!(steps[4], vec![0, 2, 3]);
    }

    #[test]
    fn a_confirmed_turn_closes_the_pair_at_the_previous_boundary() {
        // East 40 m in 10 m steps, then north.
        let steps = track(
            &[
                (0.0, 0.0),
                (10.0, 0.0),
                (20.0, 0.0),
                (30.0, 0.0),
                (40.0, 0.0),
                (40.0, 10.0),
            ],
            &AnchorConfig::default(),
        );
        assert_eq!(steps[3], vec![0]); // 30 m is not strictly inside (0, 3)
        assert_eq!(steps[4], vec![0, 3]);
        assert_eq!(steps[5], vec![0, 3, 4]); // turn at 4 confirmed at t = 5
    }

    #[test]
    fn never_holds_the_current_state_except_zero() {
        let xy: Vec<(f64, f64)> = (0..50).map(|i| (f64::from(i) * 7.0, 0.0)).collect();
        for (t, a) in track(&xy, &AnchorConfig::default()).iter().enumerate() {
            assert!(a.iter().all(|&j| j < t || j == 0), "t = {t}: {a:?}");
        }
    }

    #[test]
    fn errors_leave_the_tracker_unchanged() {
        let mut tr = AnchorTracker::new(&AnchorConfig::default()).expect("valid");
        tr.push(Point3::new(0.0, 0.0, 0.0)).expect("finite");
        let err = tr.push(Point3::new(f64::NAN, 0.0, 0.0));
        assert!(matches!(err, Err(AnchorError::NonFinite { index: 1, .. })));
        assert_eq!(tr.len(), 1);
        tr.push(Point3::new(1.0, 0.0, 0.0)).expect("finite");
        assert_eq!(tr.len(), 2);
    }

    #[test]
    fn hovering_keeps_the_first_state_as_candidate() {
        let mut tr = AnchorTracker::new(&AnchorConfig::default()).expect("valid");
        for x in [0.0, 10.0, 20.0, 20.0, 20.0] {
            tr.push(Point3::new(x, 0.0, 0.0)).expect("finite");
        }
        assert_eq!(tr.candidates().collect::<Vec<_>>(), vec![2, 4]);
        // Moving on 20 m: 30 m lies between state 2 (20 m) and state 5 (40 m);
        // tied at 10 m each way, the earliest state, 2, wins.
        tr.push(Point3::new(40.0, 0.0, 0.0)).expect("finite");
        assert_eq!(tr.memory_anchors().to_vec(), vec![0, 2]);
        tr.push(Point3::new(41.0, 0.0, 0.0)).expect("finite");
        assert_eq!(tr.memory_anchors().to_vec(), vec![0, 2]);
    }
}
