//! Policies and closed-loop rollouts: the `random`, `fixed` and `expert`
//! baselines (the paper's Random Action and Fixed Action rows, and the
//! planner as an upper bound).

use forefly_metrics::Episode;
use nalgebra::Vector3;

use crate::env::{Env, Observation, SimEnv};
use crate::episode::{EpisodeSpec, World};
use crate::error::Result;
use crate::kinematics::Action;
use crate::planner::Expert;
use crate::rng::Rng;

/// Something that flies: maps observations to actions.
pub trait Policy {
    /// Its name in tables and files.
    fn name(&self) -> &str;
    /// Whether it looks at the rendered views (blind ones skip rendering).
    fn needs_views(&self) -> bool {
        true
    }
    /// Prepares for `episode` in `world`.
    fn reset(&mut self, episode: &EpisodeSpec, world: &World) -> Result<()>;
    /// The next action.
    fn act(&mut self, observation: &Observation) -> Result<Action>;
}

/// Random actions: a uniformly random horizontal heading with a small
/// vertical part and a magnitude uniform in `[0, max_step_m]`.
#[derive(Debug, Clone)]
pub struct RandomPolicy {
    seed: u64,
    max_step_m: f64,
    rng: Rng,
}

impl RandomPolicy {
    /// A random policy, deterministic from `seed` and the episode.
    pub fn new(seed: u64, max_step_m: f64) -> Self {
        Self {
            seed,
            max_step_m,
            rng: Rng::new(seed),
        }
    }
}

impl Policy for RandomPolicy {
    fn name(&self) -> &str {
        "random"
    }
    fn needs_views(&self) -> bool {
        false
    }
    fn reset(&mut self, episode: &EpisodeSpec, _world: &World) -> Result<()> {
        self.rng = Rng::derive(self.seed, episode.index as u64 ^ (episode.map_seed << 32));
        Ok(())
    }
    fn act(&mut self, _obs: &Observation) -> Result<Action> {
        let h = self.rng.range(0.0, std::f64::consts::TAU);
        let v = self.rng.range(-0.3, 0.3);
        Ok(Action {
            direction: Vector3::new(h.cos(), h.sin(), v).normalize(),
            magnitude_m: self.rng.range(0.0, self.max_step_m),
        })
    }
}

/// Straight ahead at a fixed step, never stopping.
#[derive(Debug, Clone, Copy)]
pub struct FixedPolicy {
    step_m: f64,
}

impl FixedPolicy {
    /// Flies `step_m` metres straight ahead every step.
    pub fn new(step_m: f64) -> Self {
        Self { step_m }
    }
}

impl Policy for FixedPolicy {
    fn name(&self) -> &str {
        "fixed"
    }
    fn needs_views(&self) -> bool {
        false
    }
    fn reset(&mut self, _episode: &EpisodeSpec, _world: &World) -> Result<()> {
        Ok(())
    }
    fn act(&mut self, _obs: &Observation) -> Result<Action> {
        Ok(Action {
            direction: Vector3::x(),
            magnitude_m: self.step_m,
        })
    }
}

/// The planner, queried from the current pose at every step.
#[derive(Debug, Clone, Default)]
pub struct ExpertPolicy {
    expert: Option<Expert>,
}

impl ExpertPolicy {
    /// An expert policy (planned at each reset).
    pub fn new() -> Self {
        Self::default()
    }
}

impl Policy for ExpertPolicy {
    fn name(&self) -> &str {
        "expert"
    }
    fn needs_views(&self) -> bool {
        false
    }
    fn reset(&mut self, episode: &EpisodeSpec, world: &World) -> Result<()> {
        let goal = episode
            .gt_path
            .last()
            .copied()
            .unwrap_or(episode.target.position);
        self.expert = Some(Expert::new(
            &world.city,
            &world.occupancy,
            &goal,
            &world.planner,
        )?);
        Ok(())
    }
    fn act(&mut self, obs: &Observation) -> Result<Action> {
        match &self.expert {
            Some(e) => e.action(&obs.pose),
            None => Ok(Action::STOP),
        }
    }
}

/// Runs one episode closed loop and returns its `bench-metrics` record.
pub fn rollout(
    env: &mut SimEnv,
    policy: &mut dyn Policy,
    episode: &EpisodeSpec,
) -> Result<Episode> {
    let world = env.world(episode)?;
    policy.reset(episode, &world)?;
    let mut obs = env.reset(episode)?;
    loop {
        let action = policy.act(&obs)?;
        let t = env.step(&action)?;
        if t.done {
            break;
        }
        obs = t.observation;
    }
    env.record()
        .ok_or(crate::error::SimError::NotRunning { last_step: None })
}
