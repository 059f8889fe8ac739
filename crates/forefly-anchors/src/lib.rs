//! Route-critical anchors of ForeFly (Sec. 3.3 and appendix A.1 of the paper).
//!
//! A demonstrated route is summarised by a sparse, ordered set of *anchors*:
//! the start, the end, every turning point (`alpha_i >= tau_p`) and, on long
//! straight stretches, a *coverage anchor* about every `tau_g` metres of
//! travel. The next anchor after state `t` supervises the route-critical
//! future latent, `kappa_t` steps ahead; the anchors of the executed prefix
//! form the route-critical memory.
//!
//! The central design choice is that both uses share one definition but not
//! one code path: [`route_anchors`] builds the anchors of a complete
//! trajectory in one `O(T)` pass (training targets, `kappa_t`), and
//! [`AnchorTracker`] maintains the memory anchor set `A_t` of Algorithm 1 in
//! `O(1)` amortised work per pushed position, seeing only the observed prefix,
//! so no future state can leak into the model's input. The two agree by
//! construction of the paper (`A_{T-1} ∪ {T-1} = A`), and the property tests
//! check it.
//!
//! Positions are `nalgebra::Point3<f64>` in metres; angles in configs are
//! degrees, converted to radians once when a config is validated; indices are
//! 0-based (the paper counts from 1).
//!
//! ```rust
//! use forefly_anchors::{AnchorConfig, AnchorTracker, Point3, route_anchors};
//!
//! // 40 m east, then 40 m north: a 90-degree turn at state 1.
//! let flight = [
//!     Point3::new(0.0, 0.0, 30.0),
//!     Point3::new(40.0, 0.0, 30.0),
//!     Point3::new(40.0, 40.0, 30.0),
//! ];
//! let offline = route_anchors(&flight, &AnchorConfig::default())?; // training targets
//! assert_eq!(offline.anchors(), &[0, 1, 2]);
//! assert_eq!(offline.kappa(0), Some(1));
//!
//! let mut online = AnchorTracker::new(&AnchorConfig::default())?; // model input
//! online.push(flight[0])?;
//! online.push(flight[1])?;
//! assert_eq!(online.memory_anchors().to_vec(), vec![0]); // the turn is not yet observable
//! online.push(flight[2])?;
//! assert_eq!(online.memory_anchors().to_vec(), vec![0, 1]);
//! # Ok::<(), forefly_anchors::AnchorError>(())
//! ```

mod config;
mod coverage;
mod error;
mod route;
mod step;
mod tracker;
mod turning;

pub use config::AnchorConfig;
pub use error::{AnchorError, Axis, Result};
pub use route::{RouteAnchors, route_anchors};
pub use step::cumulative_distance;
pub use tracker::{AnchorTracker, MemoryAnchors};
pub use turning::turning_angle;

pub use nalgebra::Point3;

/// The examples of `README.md`, run as doctests.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;
