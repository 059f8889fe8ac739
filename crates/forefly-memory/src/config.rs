//! Memory sizes (the paper's `R` and tokens per frame) and the anchor rule.

use forefly_anchors::AnchorConfig;

use crate::error::{MemoryError, Result};

/// Parameters of the dual memory (appendix A.2 and Algorithm 1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MemoryConfig {
    /// Recent window `R`: frames kept in the recent memory, the current one
    /// included (paper: 5). Must be `>= 1`.
    pub recent_frames: usize,
    /// Local tokens `N` per frame besides the global token (paper: 16, from a
    /// 4x4 pooling of the patch grid).
    pub local_tokens: usize,
    /// The route-critical anchor rule (`tau_p`, `tau_g`).
    pub anchors: AnchorConfig,
}

impl Default for MemoryConfig {
    fn default() -> Self {
        Self {
            recent_frames: 5,
            local_tokens: 16,
            anchors: AnchorConfig::default(),
        }
    }
}

impl MemoryConfig {
    /// Checks every field, naming the first one out of its domain.
    pub fn validate(&self) -> Result<()> {
        if self.recent_frames == 0 {
            return Err(MemoryError::InvalidConfig {
                field: "recent_frames",
                value: 0,
                reason: "must be >= 1 (the current frame is always recent)",
            });
        }
        self.anchors.validate()?;
        Ok(())
    }
}
