//! Aerial VLN metrics under the TravelUAV protocol (paper Sec. 4.1, Tables 1-2).
//!
//! Per episode ([`Protocol::evaluate`]): navigation error NE to the last
//! ground-truth position, success (stopped, no collision, within `r = 20 m`
//! of the target), oracle success, and SPL against the ground-truth length
//! minus `r`. Per report ([`Evaluation`]): mean NE in metres and SR, OSR, SPL
//! in percent, with counts, for Full/Easy/Hard of the groups `all`, `seen`,
//! `unseen_map`, `unseen_object` and `unseen`.
//!
//! The design choice is that metrics compose: each is a type implementing
//! [`EpisodeMetric`] (a key, a label, a scale and a per-episode score), and a
//! report averages whatever list it is given, so adding a metric touches one
//! type and no table code. No burn here: the crate scores positions only.

mod episode;
mod error;
mod jsonl;
mod metric;
mod protocol;
mod report;

pub use episode::{Episode, Split, path_length_m};
pub use error::{MetricsError, Result};
pub use jsonl::{episode_to_json, parse_episode, read_episodes};
pub use metric::{
    EpisodeMetric, NavigationError, OracleSuccessRate, Spl, SuccessRate, standard_metrics,
};
pub use protocol::{Difficulty, Outcome, Protocol};
pub use report::{Evaluation, Group, Report, Subset, Summary};

pub use nalgebra::Point3;
