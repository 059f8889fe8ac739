//! Training ForeFly (Sec. 3.4 and appendix A): the frozen visual encoder's
//! features of every frame computed once and cached as safetensors, so epochs
//! never re-encode images; batches of model inputs and targets built from
//! demonstrations with no input after `t`; the stage loop (AdamW, warm-up +
//! cosine schedule, gradient clipping, a NaN stop).

mod batch;
mod error;
mod features;
mod schedule;
mod stage;

pub use batch::{BatchShape, EpisodeView, TrainBatch, make_batch};
pub use error::{Result, TrainError};
pub use features::{EpisodeFeatures, FEATURES_KEY};
pub use schedule::Schedule;
pub use stage::{StageConfig, StepLog, TrainSet, run_stage};
