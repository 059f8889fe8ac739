//! Training data: expert demonstrations rendered from the built-in world,
//! their perturbed (DART) flights, recorded dataset folders, DAgger's
//! relabelling of flown states, and the rare-state classifiers. Imports
//! nothing of `fit/` or `run/`.

pub(crate) mod demo;
pub(crate) mod demonstrations;
pub(crate) mod perturbed;
pub(crate) mod phrase;
pub(crate) mod rare;
pub(crate) mod recorded;
pub(crate) mod relabel;
pub(crate) mod striped;
