//! The pipeline: [`base::Run`] alone in its file, each phase file adding
//! methods to it and importing only the files before it (`run_config`,
//! `validate`, `run_log`, `base`, `cache`, `prepare`, `perturbed_demos`, `dagger`, `train_model`,
//! `evaluate`, `train`).

pub(crate) mod base;
pub(crate) mod cache;
pub(crate) mod dagger;
pub(crate) mod evaluate;
pub(crate) mod lock;
pub(crate) mod perturbed_demos;
pub(crate) mod prepare;
pub(crate) mod run_config;
pub(crate) mod run_log;
pub(crate) mod train;
pub(crate) mod train_model;
pub(crate) mod validate;
