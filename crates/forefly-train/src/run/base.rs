//! [`Run`], the run every phase adds its methods to (one file per phase,
//! each importing only those before it: `cache`, `prepare`, `dagger`,
//! `train_model`, then `train`, the whole run), and the run folder's layout.

use std::path::{Path, PathBuf};

use crate::error::Result;
use crate::fit::checkpoint::{
    checkpoint_folders, latest_checkpoint, read_progress, verify_checkpoint,
};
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

/// A checkpoint folder to resume from and where it stands.
type ResumePoint = Option<(PathBuf, Progress)>;

impl Run<'_> {
    /// The checkpoint a resumed run continues from, if any: the one
    /// `latest` names when it reads back whole ([`verify_checkpoint`]),
    /// else the newest other one that does.
    pub fn resume_point(&self) -> Result<Option<(PathBuf, Progress)>> {
        self.resume_point_skipping().map(|(point, _)| point)
    }

    /// [`Run::resume_point`] and a line for each checkpoint passed over as
    /// damaged. Every checkpoint damaged is an error naming the first: the
    /// run never starts afresh over a folder it could have resumed.
    pub(crate) fn resume_point_skipping(&self) -> Result<(ResumePoint, Vec<String>)> {
        let mut skipped = Vec::new();
        if !self.resume {
            return Ok((None, skipped));
        }
        let root = self.out.join(CHECKPOINTS_DIR);
        let mut first_err = None;
        let latest = match latest_checkpoint(&root) {
            Ok(dir) => dir,
            Err(e) => {
                skipped.push(format!("{e}"));
                first_err.get_or_insert(e);
                None
            }
        };
        let mut candidates: Vec<PathBuf> = latest.into_iter().collect();
        for (dir, _) in checkpoint_folders(&root)? {
            if !candidates.contains(&dir) {
                candidates.push(dir);
            }
        }
        for dir in candidates {
            match verify_checkpoint(&dir).and_then(|()| read_progress(&dir)) {
                Ok(p) => return Ok((Some((dir, p)), skipped)),
                Err(e) => {
                    skipped.push(format!("{e}"));
                    first_err.get_or_insert(e);
                }
            }
        }
        match first_err {
            Some(e) => Err(e),
            None => Ok((None, skipped)),
        }
    }
}
