//! [`Run`], the run every phase adds its methods to (one file per phase,
//! each importing only those before it: `cache`, `prepare`, `dagger`,
//! `train_model`, then `train`, the whole run), and the run folder's layout.

use std::path::{Path, PathBuf};

use crate::error::Result;
use crate::fit::checkpoint::{latest_checkpoint, read_progress};
use crate::fit::devices::Devices;
use crate::observer::Observer;
use crate::phase::Progress;
use crate::run::run_config::RunConfig;

/// The trained model's folder in a run folder.
pub const MODEL_DIR: &str = "model";
/// Where the model is saved before the DAgger rounds (for the comparison).
pub const NO_DAGGER_DIR: &str = "model-no-dagger";
/// The last step's weights when the run's model is a weight average
/// ([`RunConfig::ema_decay`]), in the run folder.
pub const LAST_DIR: &str = "model-last";
/// The training checkpoints' folder in a run folder.
pub const CHECKPOINTS_DIR: &str = "checkpoints";

/// One run: its configuration, devices, folder and observer. The phases are
/// its methods ([`Run::prepare`], [`Run::train_model`]); the whole run is
/// [`crate::train_and_evaluate`].
#[derive(Clone, Copy)]
pub struct Run<'a> {
    /// What to run.
    pub config: &'a RunConfig,
    /// Where.
    pub devices: &'a Devices,
    /// The run folder.
    pub out: &'a Path,
    /// Continue from the folder's latest checkpoint.
    pub resume: bool,
    /// Who is told.
    pub observer: &'a dyn Observer,
}

impl Run<'_> {
    /// The checkpoint a resumed run continues from, if any.
    pub fn resume_point(&self) -> Result<Option<(PathBuf, Progress)>> {
        if !self.resume {
            return Ok(None);
        }
        match latest_checkpoint(&self.out.join(CHECKPOINTS_DIR))? {
            Some(dir) => {
                let p = read_progress(&dir)?;
                Ok(Some((dir, p)))
            }
            None => Ok(None),
        }
    }
}
