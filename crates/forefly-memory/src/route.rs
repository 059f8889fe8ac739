//! The route-critical memory `M_t^c`: global tokens of the memory anchors
//! `A_t` in index order (Algorithm 1, line 22), plus the few globals that may
//! still become anchors.
//!
//! Retention is `O(|A_t|)`, not `O(t)`: [`forefly_anchors::AnchorTracker`]
//! says which states outside `A_t` can still enter a later `A_t'` (the current
//! state, and the first state of its hovering run, since coverage ties go to
//! the earliest state); every other non-anchor global is dropped at once. The
//! kept entries are sorted by index and `A_t` is always a prefix of them: the
//! candidates lie after every anchor.

use forefly_anchors::AnchorTracker;

/// Globals of `A_t` followed by those of the candidates.
#[derive(Debug, Clone)]
pub(crate) struct RouteMemory<T> {
    /// `(index, g_index)`, sorted by index.
    kept: Vec<(usize, T)>,
    /// Length of the prefix of `kept` that is settled in the tracker.
    settled: usize,
    /// Length of the prefix of `kept` that is `A_t`.
    anchors: usize,
}

impl<T> RouteMemory<T> {
    pub(crate) fn new() -> Self {
        Self {
            kept: Vec::new(),
            settled: 0,
            anchors: 0,
        }
    }

    /// Records the global of the state just pushed into `tracker` and drops the
    /// globals that can no longer become anchors.
    pub(crate) fn update(&mut self, tracker: &AnchorTracker, index: usize, global: T) {
        self.kept.push((index, global));
        let a_t = tracker.memory_anchors();
        let settled = a_t.settled();
        let candidates: Vec<usize> = tracker.candidates().collect();
        // Settled entries never leave; only the short tail after them can.
        let tail_from = self.settled;
        let mut write = tail_from;
        for read in tail_from..self.kept.len() {
            let j = self.kept[read].0;
            let keep = settled[self.settled.min(settled.len())..]
                .binary_search(&j)
                .is_ok()
                || a_t.provisional() == Some(j)
                || candidates.contains(&j);
            if keep {
                self.kept.swap(write, read);
                write += 1;
            }
        }
        self.kept.truncate(write);
        self.settled = settled.len();
        self.anchors = a_t.len();
        debug_assert!(
            self.kept[tail_from.min(self.anchors)..self.anchors]
                .iter()
                .all(|e| a_t.contains(e.0))
        );
    }

    /// `(index, g_index)` for every `index` in `A_t`, increasing.
    pub(crate) fn iter(&self) -> impl ExactSizeIterator<Item = (usize, &T)> + '_ {
        self.kept[..self.anchors].iter().map(|(i, g)| (*i, g))
    }

    pub(crate) fn len(&self) -> usize {
        self.anchors
    }

    /// Globals held, anchors and candidates together.
    pub(crate) fn retained(&self) -> usize {
        self.kept.len()
    }
}
