//! Fitting the network: the stage loop (AdamW, warm-up + cosine, clipping,
//! a NaN stop), the weight average, data-parallel gradients and devices,
//! resumable checkpoints, the encoder's pretraining and the open-loop
//! diagnostics. Imports `data/`, never `run/`.

pub(crate) mod average;
pub(crate) mod checkpoint;
pub(crate) mod detect;
pub(crate) mod detect_config;
pub(crate) mod detect_step;
pub(crate) mod devices;
pub(crate) mod open_loop;
pub(crate) mod parallel;
pub(crate) mod presence;
pub(crate) mod pretrain;
pub(crate) mod schedule;
pub(crate) mod stage;
pub(crate) mod symmetry;
