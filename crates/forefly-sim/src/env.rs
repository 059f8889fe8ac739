//! The `Env` trait and the built-in world's closed-loop environment.
//!
//! An episode ends when the policy stops (an action whose magnitude is below
//! [`UavConfig::stop_below_m`]), on a collision (the UAV stays at its last
//! free position, as TravelUAV ends the episode there), or after
//! `max_steps` actions (200, as TravelUAV's evaluation).

use std::sync::Arc;

use forefly_metrics::Episode;
use nalgebra::Point3;

use crate::camera::{CameraConfig, Renderer};
use crate::episode::{EpisodeSpec, World};
use crate::error::{Result, SimError};
use crate::image::ViewImage;
use crate::kinematics::{Action, Pose, UavConfig};
use crate::planner::PlannerConfig;
use crate::world_cache::WorldCache;

/// What the agent observes after a reset or a step.
#[derive(Debug, Clone)]
pub struct Observation {
    /// The five views (front, rear, left, right, down), when rendering is on.
    pub views: Option<[ViewImage; 5]>,
    /// The UAV pose.
    pub pose: Pose,
    /// Actions taken so far in the episode.
    pub step: usize,
}

/// Why and how a step ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepInfo {
    /// The step would have hit geometry.
    pub collided: bool,
    /// The policy issued the stop action.
    pub stopped: bool,
    /// `max_steps` actions were taken.
    pub timed_out: bool,
    /// Distance from the UAV to the target, metres.
    pub distance_to_target_m: f64,
}

/// The result of one step.
#[derive(Debug, Clone)]
pub struct Transition {
    /// The new observation.
    pub observation: Observation,
    /// Whether the episode is over.
    pub done: bool,
    /// Details.
    pub info: StepInfo,
}

/// A closed-loop navigation environment (the built-in world here; an
/// AirSim/TravelUAV bridge can implement the same trait).
pub trait Env {
    /// Starts `episode` and returns the first observation.
    fn reset(&mut self, episode: &EpisodeSpec) -> Result<Observation>;
    /// Executes one action.
    fn step(&mut self, action: &Action) -> Result<Transition>;
}

/// Environment parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnvConfig {
    /// Cameras.
    pub camera: CameraConfig,
    /// Flight limits.
    pub uav: UavConfig,
    /// The expert planner (and cruise-plane occupancy).
    pub planner: PlannerConfig,
    /// Actions per episode at most.
    pub max_steps: usize,
    /// Whether observations carry rendered views (off for blind baselines).
    pub render: bool,
}

impl Default for EnvConfig {
    fn default() -> Self {
        Self {
            camera: CameraConfig::default(),
            uav: UavConfig::default(),
            planner: PlannerConfig::default(),
            max_steps: 200,
            render: true,
        }
    }
}

struct Running {
    episode: EpisodeSpec,
    world: Arc<World>,
    pose: Pose,
    step: usize,
    path: Vec<Point3<f64>>,
    done: Option<StepInfo>,
}

/// The built-in world as an [`Env`], caching one [`World`] per map.
pub struct SimEnv {
    config: EnvConfig,
    renderer: Renderer,
    worlds: WorldCache,
    running: Option<Running>,
}

impl SimEnv {
    /// A new environment; validates the config.
    pub fn new(config: EnvConfig) -> Result<Self> {
        config.uav.validate()?;
        if config.max_steps == 0 {
            return Err(SimError::InvalidConfig {
                field: "max_steps",
                value: "0".into(),
                reason: "must be >= 1",
            });
        }
        Ok(Self {
            renderer: Renderer::new(config.camera)?,
            config,
            worlds: WorldCache::new(config.planner),
            running: None,
        })
    }

    /// Its config.
    pub fn config(&self) -> &EnvConfig {
        &self.config
    }

    /// The world of an episode's map (generated on first use, then cached).
    pub fn world(&mut self, episode: &EpisodeSpec) -> Result<Arc<World>> {
        self.world_for(episode.split, episode.map_seed)
    }

    /// The world of a split's map (generated on first use, then cached).
    pub fn world_for(
        &mut self,
        split: forefly_metrics::Split,
        map_seed: u64,
    ) -> Result<Arc<World>> {
        self.worlds.world(split, map_seed)
    }

    fn observe(&self, r: &Running) -> Observation {
        let views = self.config.render.then(|| {
            self.renderer
                .render_all(&r.world.city, &r.world.scene, &r.pose)
        });
        Observation {
            views,
            pose: r.pose,
            step: r.step,
        }
    }

    /// The running or finished episode as a `bench-metrics` record.
    pub fn record(&self) -> Option<Episode> {
        let r = self.running.as_ref()?;
        let info = r.done.unwrap_or(StepInfo {
            collided: false,
            stopped: false,
            timed_out: false,
            distance_to_target_m: 0.0,
        });
        Some(Episode {
            id: r.episode.id.clone(),
            split: r.episode.split,
            gt_path: r.episode.gt_path.clone(),
            target: r.episode.target.position,
            path: r.path.clone(),
            stopped: info.stopped,
            collided: info.collided,
        })
    }

    /// Positions executed so far (the start included).
    pub fn path(&self) -> &[Point3<f64>] {
        self.running.as_ref().map_or(&[], |r| &r.path)
    }
}

impl Env for SimEnv {
    fn reset(&mut self, episode: &EpisodeSpec) -> Result<Observation> {
        let world = self.world(episode)?;
        let r = Running {
            episode: episode.clone(),
            world,
            pose: episode.start,
            step: 0,
            path: vec![episode.start.position],
            done: None,
        };
        let obs = self.observe(&r);
        self.running = Some(r);
        Ok(obs)
    }

    fn step(&mut self, action: &Action) -> Result<Transition> {
        let uav = self.config.uav;
        let max_steps = self.config.max_steps;
        let r = self
            .running
            .as_mut()
            .ok_or(SimError::NotRunning { last_step: None })?;
        if r.done.is_some() {
            return Err(SimError::NotRunning {
                last_step: Some(r.step),
            });
        }
        let stopped = uav.is_stop(action);
        let mut collided = false;
        if !stopped {
            let next = uav.next_pose(&r.pose, action, r.step)?;
            if r.world
                .scene
                .sweep_hits(&r.pose.position, &next.position, uav.radius_m)
            {
                collided = true;
            } else {
                r.pose = next;
                r.path.push(next.position);
            }
        }
        r.step += 1;
        let timed_out = !stopped && !collided && r.step >= max_steps;
        let info = StepInfo {
            collided,
            stopped,
            timed_out,
            distance_to_target_m: (r.pose.position - r.episode.target.position).norm(),
        };
        let done = stopped || collided || timed_out;
        if done {
            r.done = Some(info);
        }
        let r = self
            .running
            .as_ref()
            .ok_or(SimError::NotRunning { last_step: None })?;
        Ok(Transition {
            observation: self.observe(r),
            done,
            info,
        })
    }
}
