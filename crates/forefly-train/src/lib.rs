//! Training ForeFly (Sec. 3.4 and appendix A): the frozen visual encoder's
//! features of every frame computed once and cached as safetensors, so epochs
//! never re-encode images; batches of model inputs and targets built from
//! demonstrations with no input after `t`; the stage loop (AdamW, warm-up +
//! cosine schedule, gradient clipping, a NaN stop); checkpoints a run resumes
//! from with the same losses; the encoder's pretraining on the world's free
//! labels; closed-loop flights of the model and DAgger's corrected states;
//! the TravelUAV navigation aids of the guidance token.

mod agent;
mod batch;
mod checkpoint;
mod demo;
mod error;
mod features;
mod guidance;
mod pretrain;
mod schedule;
mod stage;

pub use agent::{Rollout, corrected_demo, fly};
pub use batch::{BatchShape, EpisodeView, TrainBatch, make_batch};
pub use checkpoint::{
    LATEST_FILE, Progress, Resumed, latest_checkpoint, load_train_checkpoint, save_train_checkpoint,
};
pub use demo::Demo;
pub use error::{Result, TrainError};
pub use features::{EpisodeFeatures, FEATURES_KEY};
pub use guidance::{GUIDANCE_DIMS, GUIDANCE_SCALE_M, GuidanceConfig, guidance};
pub use pretrain::{PretrainConfig, PretrainLog, pretrain_encoder};
pub use schedule::Schedule;
pub use stage::{StageConfig, StepLog, TrainSet, run_stage};
