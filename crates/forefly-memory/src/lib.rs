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
