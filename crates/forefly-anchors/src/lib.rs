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
