//! What a run tells whoever started it: progress of its tasks, lines worth
//! reading, and checkpoints, at which the observer may stop the run.

use crate::error::{Result, TrainError};
use crate::phase::Progress;

/// Whether a run goes on after a checkpoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    /// Go on.
    Continue,
    /// End the run here; it resumes from this checkpoint.
    Stop,
}

/// Receives a run's progress. Every method has a do-nothing default, so a
/// library user implements only what they show; [`Silent`] shows nothing.
/// Methods take `&self` because rendering reports from several threads.
pub trait Observer: Sync {
    /// A task of `len` units begins, `done` of them already done (a resumed
    /// stage).
    fn task(&self, _name: &str, _len: usize, _done: usize) {}
    /// One unit of the current task is done; `status` is a short line of its
    /// latest figures (a training step's losses).
    fn advance(&self, _status: Option<&str>) {}
    /// The current task ended.
    fn task_done(&self) {}
    /// A line for the user: what was done, in how long, and what was skipped.
    fn note(&self, _line: &str) {}
    /// A training checkpoint was written; [`Flow::Stop`] ends the run there
    /// with [`crate::TrainError::Interrupted`].
    fn checkpointed(&self, _progress: &Progress) -> Flow {
        Flow::Continue
    }
    /// Whether the run should stop at its next safe point (a signal arrived,
    /// say): a training step writes a checkpoint and the run ends with
    /// [`crate::TrainError::Interrupted`]; pretraining and the
    /// demonstrations abandon their current unit and end with
    /// [`crate::TrainError::Stopped`]. Asked once per step or unit.
    fn stop_requested(&self) -> bool {
        false
    }
}

/// Shows nothing and never stops a run.
#[derive(Debug, Clone, Copy, Default)]
pub struct Silent;

impl Observer for Silent {}

/// [`TrainError::Stopped`] during `what` when `obs` asks the run to stop: the
/// check of a phase that keeps no checkpoint of its own, once per unit.
pub(crate) fn stop_point(obs: &dyn Observer, what: &str) -> Result<()> {
    if obs.stop_requested() {
        return Err(TrainError::Stopped {
            during: what.into(),
        });
    }
    Ok(())
}
