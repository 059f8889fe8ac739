//! One episode of a lockstep flight ([`crate::fly`]): its world, its online
//! dual memory and the states and features so far, and what the batch reads
//! of them.

use forefly_data::{ActionLabel, Sample};
use forefly_memory::{DualMemory, FrameTokens};
use forefly_sim::{EpisodeSpec, SimEnv};

use crate::batch::EpisodeView;
use crate::error::{AgentError, Result};
use crate::features::EpisodeFeatures;
use crate::inputs::Views;

/// One episode flying in lockstep: its world, memory and states so far.
pub(crate) struct Running {
    pub(crate) index: usize,
    pub(crate) env: SimEnv,
    pub(crate) spec: EpisodeSpec,
    pub(crate) tokens: Vec<u32>,
    pub(crate) memory: DualMemory<usize>,
    pub(crate) positions: Vec<[f64; 3]>,
    pub(crate) yaws: Vec<f64>,
    pub(crate) features: Option<EpisodeFeatures>,
    pub(crate) views: Vec<u8>,
    pub(crate) depth: Vec<u8>,
    /// The current views' depth, metres along each ray (the reflex's).
    pub(crate) depth_m: Vec<f32>,
}

pub(crate) fn memory_error(episode: &str, e: forefly_memory::MemoryError) -> AgentError {
    AgentError::Data(forefly_data::DataError::Memory {
        episode: episode.to_owned(),
        source: e,
    })
}

pub(crate) fn missing_features(id: &str) -> AgentError {
    AgentError::Mismatch {
        episode: id.to_owned(),
        what: "encoded frames",
        expected: 1,
        got: 0,
    }
}

impl Running {
    /// Reads an observation: its views (rendered only when `seen` is
    /// [`Views::Rendered`]; blank ones are encoded once, by the flight)
    /// and its pose into the memory.
    pub(crate) fn observe(&mut self, obs: &forefly_sim::Observation, seen: Views) -> Result<()> {
        if seen == Views::Rendered {
            let views = obs.views.as_ref().ok_or_else(|| AgentError::Mismatch {
                episode: self.spec.id.clone(),
                what: "rendered views",
                expected: 5,
                got: 0,
            })?;
            self.views.clear();
            self.depth.clear();
            self.depth_m.clear();
            for v in views {
                self.depth_m.extend_from_slice(&v.depth_m);
                self.views.extend_from_slice(&v.rgb);
                self.depth
                    .extend(v.depth_m.iter().map(|&d| forefly_data::depth_byte(d)));
            }
        }
        let p = obs.pose.position;
        self.positions.push(point(p));
        self.yaws.push(obs.pose.yaw_rad);
        let t = self.positions.len() - 1;
        self.memory
            .push(p, FrameTokens::new(t, Vec::new()))
            .map_err(|e| memory_error(&self.spec.id, e))
    }

    pub(crate) fn push_features(
        &mut self,
        frame: &[f32],
        pairs: &[f32],
        clearance: &[f32],
    ) -> Result<()> {
        match &mut self.features {
            Some(f) => f.push(frame, pairs, clearance),
            None => self.features = Some(EpisodeFeatures::first(frame, pairs, clearance)?),
        }
        Ok(())
    }

    /// The sample of the current state: memories only (no label, no target).
    pub(crate) fn sample(&self) -> Sample {
        Sample {
            t: self.positions.len() - 1,
            recent: self.memory.recent().map(|(i, _)| i).collect(),
            route: self.memory.route().map(|(i, _)| i).collect(),
            proximal_target: None,
            route_target: None,
            kappa: None,
            action: ActionLabel::STOP,
        }
    }

    pub(crate) fn view(&self) -> Result<EpisodeView<'_>> {
        Ok(EpisodeView {
            tokens: &self.tokens,
            positions: &self.positions,
            yaws: &self.yaws,
            target: point(self.spec.target.position),
            features: self
                .features
                .as_ref()
                .ok_or_else(|| missing_features(&self.spec.id))?,
            phrase: None,
        })
    }
}

pub(crate) fn point(p: nalgebra::Point3<f64>) -> [f64; 3] {
    [p.x, p.y, p.z]
}
