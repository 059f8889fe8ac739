//! ForeFly's training objective (Sec. 3.4, eq. `training_objective`):
//! `L = L_W + L_A`, the dual-horizon world loss on latent predictions and the
//! action loss on waypoints.
//!
//! The design choice is composition: every term is a type implementing
//! [`LossTerm`] over one [`LossBatch`], an [`Objective`] is a weighted list of
//! terms, and it returns each term's value beside the total so a training loop
//! logs them without recomputing. The crate knows nothing of the simulator or
//! the data format.

mod action;
mod batch;
mod objective;
mod target;
mod term;
mod world;

pub use action::{ActionLoss, DirectionLoss};
pub use batch::LossBatch;
pub use objective::Objective;
pub use target::{PhraseLoss, TargetBelowLoss};
pub use term::{BatchCounts, LossTerm, TermValue};
pub use world::{WorldLoss, horizon_loss};
