//! ForeFly's online dual memory (Sec. 3.3, appendix A.2, Algorithm 1).
//!
//! Two memories condition the foresight queries at step `t`:
//! - the **recent memory** `M_t^p`: all `1 + N` tokens of the latest
//!   `min(R, t+1)` front-view frames (`R = 5`, `N = 16` in the paper);
//! - the **route-critical memory** `M_t^c`: the global token of every memory
//!   anchor in `A_t`, from the online anchor tracker of `forefly-anchors`.
//!
//! The design choice is what to keep. A naive memory caches every global
//! because a coverage anchor of the open segment may, in principle, land
//! anywhere; in fact only the current state and the first state of its
//! hovering run can still enter a later `A_t'`, so [`DualMemory`] holds
//! `O(R + |A_t|)` frames however long the flight. The payload `T` is generic
//! (tensor rows in the model, frame indices in `cargo xtask memory-trace`), so
//! this crate knows nothing of burn. Both memories come from the executed
//! prefix only: no future state or anchor can enter them.
//!
//! ```rust
//! use forefly_memory::{
//!     AnchorConfig, DualMemory, FrameTokens, MemoryConfig, MemoryError, Point3,
//! };
//!
//! // Two recent frames of one global and two local tokens each.
//! let config = MemoryConfig {
//!     recent_frames: 2,
//!     local_tokens: 2,
//!     anchors: AnchorConfig::default(), // tau_p = 20 deg, tau_g = 30 m
//! };
//! let mut memory = DualMemory::new(config)?;
//! // The tokens of frame t name it: global "g<t>", locals "l<t>a", "l<t>b".
//! let frame =
//!     |t: usize| FrameTokens::new(format!("g{t}"), vec![format!("l{t}a"), format!("l{t}b")]);
//!
//! // 40 m east, then 80 m north: a 90-degree turn at state 1.
//! let flight = [
//!     Point3::new(0.0, 0.0, 30.0),
//!     Point3::new(40.0, 0.0, 30.0),
//!     Point3::new(40.0, 40.0, 30.0),
//!     Point3::new(40.0, 80.0, 30.0),
//! ];
//! for (t, &p) in flight.iter().enumerate() {
//!     memory.push(p, frame(t))?;
//! }
//! assert_eq!(memory.len(), 4);
//!
//! // M_t^p: every token of the latest R = 2 frames, oldest first.
//! let recent: Vec<(usize, Vec<&str>)> = memory
//!     .recent()
//!     .map(|(i, f)| (i, f.iter().map(String::as_str).collect()))
//!     .collect();
//! assert_eq!(
//!     recent,
//!     [(2, vec!["g2", "l2a", "l2b"]), (3, vec!["g3", "l3a", "l3b"])]
//! );
//!
//! // M_t^c: the global token of every memory anchor in A_3: the start, the
//! // turn, and state 2, the coverage anchor nearest 30 m past the turn.
//! let route: Vec<(usize, &str)> = memory.route().map(|(i, g)| (i, g.as_str())).collect();
//! assert_eq!(route, [(0, "g0"), (1, "g1"), (2, "g2")]);
//! assert_eq!(memory.anchors().to_vec(), vec![0, 1, 2]);
//!
//! // A frame with the wrong token count is rejected and changes nothing.
//! let short = FrameTokens::new("g4".to_string(), vec![]);
//! assert_eq!(
//!     memory.push(Point3::new(40.0, 120.0, 30.0), short),
//!     Err(MemoryError::LocalTokenCount {
//!         index: 4,
//!         expected: 2,
//!         got: 0
//!     })
//! );
//! assert_eq!(memory.len(), 4);
//! # Ok::<(), MemoryError>(())
//! ```

mod config;
mod dual;
mod error;
mod frame;
mod recent;
mod route;

pub use config::MemoryConfig;
pub use dual::DualMemory;
pub use error::{MemoryError, Result};
pub use frame::FrameTokens;

// The anchor types this crate's API takes and returns, so that a user of
// `forefly-memory` alone can name them.
pub use forefly_anchors::{AnchorConfig, AnchorError, AnchorTracker, MemoryAnchors, Point3};

/// The examples of `README.md`, run as doctests.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;
