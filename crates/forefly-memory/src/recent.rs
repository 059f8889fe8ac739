//! The recent visual memory `M_t^p`: a FIFO of the latest `min(R, t+1)`
//! frames, the current one included (Algorithm 1, lines 2-3).

use std::collections::VecDeque;

use crate::frame::FrameTokens;

/// FIFO of the latest `R` frames with their state indices.
#[derive(Debug, Clone)]
pub(crate) struct RecentMemory<T> {
    capacity: usize,
    frames: VecDeque<(usize, FrameTokens<T>)>,
}

impl<T> RecentMemory<T> {
    pub(crate) fn new(capacity: usize) -> Self {
        Self {
            capacity,
            frames: VecDeque::with_capacity(capacity + 1),
        }
    }

    pub(crate) fn push(&mut self, index: usize, frame: FrameTokens<T>) {
        self.frames.push_back((index, frame));
        while self.frames.len() > self.capacity {
            self.frames.pop_front();
        }
    }

    pub(crate) fn iter(&self) -> impl ExactSizeIterator<Item = (usize, &FrameTokens<T>)> + '_ {
        self.frames.iter().map(|(i, f)| (*i, f))
    }

    pub(crate) fn len(&self) -> usize {
        self.frames.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keeps_the_latest_frames_including_the_current_one() {
        let mut m = RecentMemory::new(3);
        for t in 0..5 {
            m.push(t, FrameTokens::new(t, vec![]));
            let idx: Vec<usize> = m.iter().map(|(i, _)| i).collect();
            assert_eq!(idx, ((t + 1).saturating_sub(3)..=t).collect::<Vec<_>>());
        }
        assert_eq!(m.len(), 3);
    }
}
