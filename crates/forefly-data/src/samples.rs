//! Training samples of one demonstration (appendix A.1 "Adaptive future
//! target", A.2, A.3).
//!
//! For every state `t < T-1`: the inputs are the positions `0..=t`, the
//! current five views (frame `t`), the recent-memory frames and the
//! route-memory frames of the online tracker after `t` (Algorithm 1); the
//! targets are the front view of `t+1` (proximal) and of `a_t^+` (route-critical,
//! from the offline anchors of the whole demonstration); the action label is
//! the next waypoint relative to the current pose, in the body frame, as
//! (unit direction, magnitude). The terminal state is a sample too, labelled
//! with the stop action (magnitude 0) and no latent targets. Inputs never
//! contain a state after `t`, targets always do: no leakage.

use forefly_anchors::{AnchorConfig, route_anchors};
use forefly_memory::{DualMemory, FrameTokens, MemoryConfig};
use nalgebra::Vector3;

use crate::episode::PoseRecord;
use crate::error::{DataError, Result};

/// Sample-building parameters.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SampleConfig {
    /// Recent window `R` and the anchor rule.
    pub memory: MemoryConfig,
}

impl SampleConfig {
    /// The anchor rule.
    pub fn anchors(&self) -> &AnchorConfig {
        &self.memory.anchors
    }
}

/// An action label `(d, Δρ)` in the body frame of the current pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActionLabel {
    /// Unit direction (`x` forward, `y` left, `z` up); `+x` for a stop.
    pub direction: [f64; 3],
    /// Magnitude, metres (0 for a stop).
    pub magnitude_m: f64,
}

impl ActionLabel {
    /// The stop label.
    pub const STOP: ActionLabel = ActionLabel {
        direction: [1.0, 0.0, 0.0],
        magnitude_m: 0.0,
    };
}

/// The label that moves from `from` to `to` (metres): the world
/// displacement rotated by `-yaw` into the body frame.
pub fn action_label(from: &PoseRecord, to: &[f64; 3]) -> ActionLabel {
    let d = Vector3::new(
        to[0] - from.position[0],
        to[1] - from.position[1],
        to[2] - from.position[2],
    );
    let (s, c) = from.yaw_rad.sin_cos();
    let body = Vector3::new(c * d.x + s * d.y, -s * d.x + c * d.y, d.z);
    let m = body.norm();
    if m > 0.0 {
        ActionLabel {
            direction: [body.x / m, body.y / m, body.z / m],
            magnitude_m: m,
        }
    } else {
        ActionLabel::STOP
    }
}

/// One training sample; all fields are state indices of the episode.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// The current state `t`; the history is `0..=t`, the current views frame `t`.
    pub t: usize,
    /// `M_t^p`: frames of the recent memory, oldest first.
    pub recent: Vec<usize>,
    /// `M_t^c`: frames of the route memory `A_t`, increasing.
    pub route: Vec<usize>,
    /// Proximal target frame `t + 1` (`None` at the terminal state).
    pub proximal_target: Option<usize>,
    /// Route-critical target frame `a_t^+` (`None` at the terminal state).
    pub route_target: Option<usize>,
    /// `kappa_t = a_t^+ - t`.
    pub kappa: Option<usize>,
    /// The action label.
    pub action: ActionLabel,
}

impl Sample {
    /// Whether this is the terminal (stop) sample.
    pub fn is_terminal(&self) -> bool {
        self.proximal_target.is_none()
    }

    /// Every frame index the model may read as input.
    pub fn input_frames(&self) -> impl Iterator<Item = usize> + '_ {
        (0..=self.t)
            .chain(self.recent.iter().copied())
            .chain(self.route.iter().copied())
    }

    /// The frame indices used as targets.
    pub fn target_frames(&self) -> impl Iterator<Item = usize> + '_ {
        self.proximal_target.into_iter().chain(self.route_target)
    }
}

/// The samples of one demonstration (`T` samples: `T-1` moves and the stop).
pub fn build_samples(
    episode: &str,
    poses: &[PoseRecord],
    cfg: &SampleConfig,
) -> Result<Vec<Sample>> {
    let wrap = |e: forefly_memory::MemoryError| DataError::Memory {
        episode: episode.to_owned(),
        source: e,
    };
    let positions: Vec<_> = poses.iter().map(PoseRecord::point).collect();
    let offline = route_anchors(&positions, cfg.anchors()).map_err(|e| wrap(e.into()))?;
    let next = offline.next_anchors();
    let mut memory = DualMemory::new(MemoryConfig {
        local_tokens: 0,
        ..cfg.memory
    })
    .map_err(wrap)?;
    let mut out = Vec::with_capacity(poses.len());
    for (t, pose) in poses.iter().enumerate() {
        memory
            .push(pose.point(), FrameTokens::new(t, Vec::new()))
            .map_err(wrap)?;
        let terminal = t + 1 == poses.len();
        out.push(Sample {
            t,
            recent: memory.recent().map(|(i, _)| i).collect(),
            route: memory.route().map(|(i, _)| i).collect(),
            proximal_target: (!terminal).then_some(t + 1),
            route_target: next[t],
            kappa: next[t].map(|a| a - t),
            action: if terminal {
                ActionLabel::STOP
            } else {
                action_label(pose, &poses[t + 1].position)
            },
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_are_in_the_body_frame() {
        // Facing +y (yaw 90 deg), a waypoint 3 m along +y is 3 m forward.
        let p = PoseRecord {
            position: [1.0, 1.0, 10.0],
            yaw_rad: std::f64::consts::FRAC_PI_2,
        };
        let a = action_label(&p, &[1.0, 4.0, 10.0]);
        assert!((a.direction[0] - 1.0).abs() < 1e-12 && a.direction[1].abs() < 1e-12);
        assert!((a.magnitude_m - 3.0).abs() < 1e-12);
        // A waypoint along -x is to the left.
        let a = action_label(&p, &[-1.0, 1.0, 10.0]);
        assert!((a.direction[1] - 1.0).abs() < 1e-12);
        assert_eq!(action_label(&p, &p.position), ActionLabel::STOP);
    }
}
