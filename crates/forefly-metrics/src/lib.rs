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
//!
//! ```rust
//! use forefly_metrics::{
//!     Episode, Evaluation, Group, MetricsError, Point3, Protocol, Split, Subset,
//! };
//!
//! // A straight 100 m ground-truth route to a target at its end; the agent
//! // flies along it and stops at `stop_x` metres.
//! let episode = |id: &str, split: Split, stop_x: f64| Episode {
//!     id: id.into(),
//!     split,
//!     gt_path: vec![Point3::origin(), Point3::new(100.0, 0.0, 0.0)],
//!     target: Point3::new(100.0, 0.0, 0.0),
//!     path: vec![Point3::origin(), Point3::new(stop_x, 0.0, 0.0)],
//!     stopped: true,
//!     collided: false,
//! };
//! let mut evaluation = Evaluation::new(Protocol::default())?; // r = 20 m
//!
//! // 10 m short: within the radius, a success; SPL = (100 - 20) / 90.
//! let near = evaluation.add(&episode("near", Split::Seen, 90.0))?;
//! assert_eq!(
//!     (near.ne_m, near.success, near.spl),
//!     (10.0, true, 80.0 / 90.0)
//! );
//! // 60 m short: a failure, and the target was never within reach.
//! let far = evaluation.add(&episode("far", Split::UnseenMap, 40.0))?;
//! assert_eq!(
//!     (far.ne_m, far.success, far.oracle_success),
//!     (60.0, false, false)
//! );
//!
//! let report = evaluation.report();
//! assert_eq!(report.get(Group::All, Subset::Full).n, 2);
//! assert_eq!(report.value(Group::All, Subset::Full, "sr"), Some(50.0)); // percent
//! assert_eq!(report.value(Group::All, Subset::Full, "ne"), Some(35.0)); // metres
//! assert_eq!(report.value(Group::Seen, Subset::Easy, "sr"), Some(100.0));
//! assert_eq!(report.value(Group::Unseen, Subset::Full, "sr"), Some(0.0));
//! // Both routes are Easy (<= 250 m): the Hard subset is empty.
//! assert_eq!(report.get(Group::All, Subset::Hard).n, 0);
//! assert_eq!(report.value(Group::All, Subset::Hard, "sr"), None);
//! # Ok::<(), MetricsError>(())
//! ```

mod atomic;
mod episode;
mod error;
mod files;
mod jsonl;
mod metric;
mod protocol;
mod report;
mod table;

pub use atomic::write_atomic;
pub use episode::{Episode, Split, path_length_m};
pub use error::{MetricsError, Result};
pub use files::{
    MAX_BINARY_BYTES, MAX_JSON_BYTES, bounded_lines, memory_budget, open_regular,
    parse_json_strict, read_regular, read_regular_binary, read_regular_text, unknown_key,
};
pub use jsonl::{episode_to_json, parse_episode, read_episodes, write_episodes};
pub use metric::{
    EndRate, EpisodeMetric, NavigationError, OracleSuccessRate, Spl, SuccessRate, outcome_metrics,
    standard_metrics,
};
pub use protocol::{Difficulty, EndState, Outcome, Protocol};
pub use report::{Evaluation, Group, Report, Subset, Summary};
pub use table::{cell, outcome_table, policy_table, variant_table};

pub use nalgebra::Point3;

/// The examples of `README.md`, run as doctests.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;
