//! Dev-only fixtures shared by the tests and benches of forefly-rs.
//!
//! - [`trajectories`]: deterministic trajectory generators (integer-grid walks
//!   with exact ties and hovering, smooth float flights, long straight runs).
//! - [`reference`](mod@reference): literal, deliberately naive implementations of the paper's
//!   anchor construction (appendix A.1) and Algorithm 1, written from the text
//!   without sharing code with `forefly-anchors`, to cross-check it.
//! - [`files`]: scratch folders removed after their test, scratch copies of
//!   fixture folders.
//! - [`fuzz`]: inputs for the parsers' fuzz tests (arbitrary bytes and
//!   mutations of valid files) and [`fuzz::PeakAlloc`], the allocator that
//!   lets them assert no allocation past the bounds.

pub mod files;
pub mod fuzz;
pub mod reference;
pub mod rng;
pub mod trajectories;
