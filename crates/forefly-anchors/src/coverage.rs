//! Distance-coverage anchors between two consecutive event anchors
//! (appendix A.1).
//!
//! ```text
//! s(u, j) = D_j - D_u
//! j*_m    = argmin_{u < j < v} |s(u, j) - m tau_g|,   m >= 1,  m tau_g < s(u, v)
//! ```
//! ties resolved to the earlier `j`, duplicates removed.
//!
//! `s(u, j)` is non-decreasing in `j`, so for each `m` the minimiser is either
//! the first state at or beyond `m tau_g` or the last state before it. A
//! pointer walks forward over `j` as `m` grows: `O(v - u + M)` for a pair with
//! `M` multiples, instead of the literal `O((v - u) M)`. The result is
//! identical to the literal argmin, ties included, including ties between
//! distinct distances whose rounded differences `|s - m tau_g|` coincide (a
//! binary search finds the earliest such state).

/// Appends to `out` (sorted, without duplicates) the coverage anchors of the
/// consecutive event pair `u < v`, given the cumulative distances `d` (metres)
/// and `tau_g = spacing_m` (metres). Nothing is added when `v <= u + 1`.
pub(crate) fn coverage_anchors_between(
    d: &[f64],
    u: usize,
    v: usize,
    spacing_m: f64,
    out: &mut Vec<usize>,
) {
    if v <= u + 1 {
        return;
    }
    let d_u = d[u];
    let s = |j: usize| d[j] - d_u;
    let total = s(v);
    // `k` is the first interior state with s(u, k) >= m tau_g, or `v` if none.
    let mut k = u + 1;
    let mut m: u64 = 1;
    loop {
        let target = m as f64 * spacing_m;
        if target >= total {
            break;
        }
        while k < v && s(k) < target {
            k += 1;
        }
        let above = (k < v).then(|| (k, (s(k) - target).abs()));
        let below = (k > u + 1).then(|| {
            let last = k - 1;
            let diff = (s(last) - target).abs();
            // Below `target` the difference is non-increasing in `j`; the states
            // sharing the minimal difference form a suffix of (u, last].
            let first = if last > u + 1 && (s(last - 1) - target).abs() == diff {
                let lo = u + 1;
                lo + d[lo..=last].partition_point(|&dj| ((dj - d_u) - target).abs() > diff)
            } else {
                last
            };
            (first, diff)
        });
        let j = match (below, above) {
            (Some((jb, db)), Some((ja, da))) => {
                if db <= da {
                    jb
                } else {
                    ja
                }
            }
            (Some((jb, _)), None) => jb,
            (None, Some((ja, _))) => ja,
            // Unreachable: v > u + 1 guarantees an interior state on one side.
            (None, None) => break,
        };
        if out.last() != Some(&j) {
            out.push(j);
        }
        m += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cover(d: &[f64], spacing: f64) -> Vec<usize> {
        let mut out = Vec::new();
        coverage_anchors_between(d, 0, d.len() - 1, spacing, &mut out);
        out
    }

    #[test]
    fn straight_unit_steps() {
        // 0..=100 m in 1 m steps, tau_g = 30: the states at 30, 60 and 90 m.
        let d: Vec<f64> = (0..=100).map(f64::from).collect();
        assert_eq!(cover(&d, 30.0), vec![30, 60, 90]);
        // A multiple equal to s(u, v) is not strictly inside: 0..=90 gives 30, 60.
        assert_eq!(cover(&d[..=90], 30.0), vec![30, 60]);
    }

    #[test]
    fn exact_ties_go_to_the_earlier_state() {
        // s = 0, 29, 31, 62: |29 - 30| == |31 - 30| -> state 1; 60: 62 (diff 2) vs 31 (29).
        assert_eq!(cover(&[0.0, 29.0, 31.0, 62.0, 70.0], 30.0), vec![1, 3]);
    }

    #[test]
    fn hovering_ties_pick_the_first_state_of_the_run() {
        // States 2, 3, 4 all sit at 30 m: the first of them wins.
        assert_eq!(cover(&[0.0, 10.0, 30.0, 30.0, 30.0, 45.0], 30.0), vec![2]);
        // Hovering below the target: states 1..=3 at 25 m, state 4 at 40 m.
        assert_eq!(cover(&[0.0, 25.0, 25.0, 25.0, 40.0, 50.0], 30.0), vec![1]);
    }

    #[test]
    fn one_long_step_maps_several_multiples_to_one_state() {
        // s = 0, 10, 100, 110 with tau_g = 30: m = 1 -> state 1 (20 vs 70),
        // m = 2 -> 2 (|10-60| = 50 vs 40), m = 3 -> 2.
        assert_eq!(cover(&[0.0, 10.0, 100.0, 110.0], 30.0), vec![1, 2]);
        assert!(cover(&[0.0, 100.0], 30.0).is_empty());
    }
}
