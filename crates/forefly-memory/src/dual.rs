//! The online dual memory of Algorithm 1: one push per executed state.

use forefly_anchors::{AnchorTracker, MemoryAnchors, Point3};

use crate::config::MemoryConfig;
use crate::error::{MemoryError, Result};
use crate::frame::FrameTokens;
use crate::recent::RecentMemory;
use crate::route::RouteMemory;

/// Recent and route-critical memories, built from the executed prefix only.
///
/// Each [`push`](Self::push) brings the position `p_t` (metres) and the
/// front-view tokens `x_t` of state `t`; afterwards [`recent`](Self::recent)
/// is `M_t^p` (the latest `min(R, t+1)` frames, all `1 + N` tokens) and
/// [`route`](Self::route) is `M_t^c` (the global tokens of `A_t`). Retained
/// state is `O(R + |A_t|)` frames.
#[derive(Debug, Clone)]
pub struct DualMemory<T> {
    config: MemoryConfig,
    tracker: AnchorTracker,
    recent: RecentMemory<T>,
    route: RouteMemory<T>,
}

impl<T: Clone> DualMemory<T> {
    /// An empty memory; validates `config`.
    pub fn new(config: MemoryConfig) -> Result<Self> {
        config.validate()?;
        Ok(Self {
            tracker: AnchorTracker::new(&config.anchors)?,
            recent: RecentMemory::new(config.recent_frames),
            route: RouteMemory::new(),
            config,
        })
    }

    /// Observes state `t = self.len()`: its position and its front-view tokens.
    ///
    /// On error (wrong token count, non-finite position) nothing changes.
    pub fn push(&mut self, position: Point3<f64>, frame: FrameTokens<T>) -> Result<()> {
        let index = self.tracker.len();
        if frame.locals.len() != self.config.local_tokens {
            return Err(MemoryError::LocalTokenCount {
                index,
                expected: self.config.local_tokens,
                got: frame.locals.len(),
            });
        }
        self.tracker.push(position)?;
        self.route
            .update(&self.tracker, index, frame.global.clone());
        self.recent.push(index, frame);
        Ok(())
    }

    /// Number of states pushed.
    pub fn len(&self) -> usize {
        self.tracker.len()
    }

    /// Whether nothing has been pushed yet.
    pub fn is_empty(&self) -> bool {
        self.tracker.is_empty()
    }

    /// `M_t^p`: `(index, tokens)` of the latest `min(R, t+1)` frames, oldest
    /// first, the current frame last.
    pub fn recent(&self) -> impl ExactSizeIterator<Item = (usize, &FrameTokens<T>)> + '_ {
        self.recent.iter()
    }

    /// `M_t^c`: `(index, g_index)` for each memory anchor in `A_t`, increasing.
    pub fn route(&self) -> impl ExactSizeIterator<Item = (usize, &T)> + '_ {
        self.route.iter()
    }

    /// The memory anchor set `A_t`.
    pub fn anchors(&self) -> MemoryAnchors<'_> {
        self.tracker.memory_anchors()
    }

    /// The anchor tracker behind the route memory.
    pub fn tracker(&self) -> &AnchorTracker {
        &self.tracker
    }

    /// Frames whose tokens are held: recent frames plus route globals
    /// (anchors and the at most two states that may still become anchors).
    pub fn retained_frames(&self) -> usize {
        self.recent.len() + self.route.retained()
    }

    /// `|M_t^c|`.
    pub fn route_len(&self) -> usize {
        self.route.len()
    }
}
