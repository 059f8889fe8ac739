//! Demonstrations with injected noise (DART, Laskey et al., 2017): the
//! expert flies a training episode while every action it executes is turned
//! by a slowly varying random yaw, and each visited state is labelled with
//! the expert's clean action from there (re-planned from that pose, as a
//! DAgger label is). The states a learned policy drifts into, a few metres
//! off the street's centre and headed at a wall, then carry the expert's way
//! back, without flying the policy (what a DAgger round costs). Like DAgger
//! states they have no latent targets: what followed them came from the
//! noisy action, not from the label.

use forefly_agent::EpisodeFeatures;
use forefly_data::{ActionLabel, Frames, PoseRecord, SampleConfig, VIEWS};
use forefly_model::{InstructionTokenizer, VisualEncoder};
use forefly_sim::{Action, CameraConfig, Env, EnvConfig, EpisodeSpec, Expert, Rng, SimEnv};
use nalgebra::{Rotation3, Vector3};

use crate::data::demo::Demo;
use crate::data::phrase::spec_phrase;
use crate::data::relabel::{expert_label, route_deviation_m};
use crate::error::{Result, TrainError};

/// The step-to-step correlation of the added yaw in a run
/// ([`PerturbConfig::correlation`]): a drift over about ten steps (30 m).
pub(crate) const PERTURB_CORRELATION: f64 = 0.9;

/// How the executed actions are disturbed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct PerturbConfig {
    /// Standard deviation of the yaw added to each executed action, degrees.
    pub(crate) sigma_deg: f64,
    /// Correlation of the added yaw from one step to the next (0: white
    /// noise; near 1: a slow drift, the kind that ends at a wall).
    pub(crate) correlation: f64,
    /// States farther than this from the ground-truth route (horizontally,
    /// metres) end the demonstration.
    pub(crate) max_deviation_m: f64,
    /// Seed of the noise (each episode draws its own stream from it).
    pub(crate) seed: u64,
}

/// A standard normal draw (Box-Muller).
fn normal(rng: &mut Rng) -> f64 {
    let u = rng.unit().max(1e-12);
    let v = rng.unit();
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

/// FNV-1a of an episode id: its noise stream.
fn stream(id: &str) -> u64 {
    id.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// The states of one perturbed flight, their clean labels and views.
pub(crate) struct PerturbedFlight {
    spec: EpisodeSpec,
    poses: Vec<PoseRecord>,
    labels: Vec<ActionLabel>,
    frames: Frames,
}

/// The expert's flight of `spec` under `cfg`'s noise, views rendered at
/// `view_px` (no network involved: threads can fly several). `None` when
/// not one state can be labelled.
pub(crate) fn perturbed_flight(
    spec: &EpisodeSpec,
    view_px: usize,
    cfg: &PerturbConfig,
) -> Result<Option<PerturbedFlight>> {
    let mut env = SimEnv::new(EnvConfig {
        camera: CameraConfig {
            width: view_px,
            height: view_px,
            ..CameraConfig::default()
        },
        render: true,
        ..EnvConfig::default()
    })?;
    let world = env.world(spec)?;
    let goal = spec.gt_path.last().copied().unwrap_or(spec.target.position);
    let expert = Expert::new(&world.city, &world.occupancy, &goal, &world.planner)?;
    let mut rng = Rng::derive(cfg.seed, stream(&spec.id));
    let sigma = cfg.sigma_deg.to_radians();
    let rho = cfg.correlation.clamp(0.0, 1.0);
    let mut yaw_noise = sigma * normal(&mut rng);
    let (mut poses, mut labels) = (Vec::new(), Vec::new());
    let (mut rgb, mut depth) = (Vec::new(), Vec::new());
    let mut obs = env.reset(spec)?;
    loop {
        let p = obs.pose.position;
        if route_deviation_m(&spec.gt_path, [p.x, p.y, p.z]) > cfg.max_deviation_m {
            break;
        }
        let Ok(clean) = expert.action(&obs.pose) else {
            break;
        };
        let views = obs.views.as_ref().ok_or_else(|| TrainError::Mismatch {
            episode: spec.id.clone(),
            what: "rendered views",
            expected: VIEWS.len(),
            got: 0,
        })?;
        for v in views {
            rgb.extend_from_slice(&v.rgb);
            depth.extend(v.depth_m.iter().map(|&d| forefly_data::depth_byte(d)));
        }
        poses.push(PoseRecord {
            position: [p.x, p.y, p.z],
            yaw_rad: obs.pose.yaw_rad,
        });
        let label = expert_label(&clean);
        labels.push(label);
        if label == ActionLabel::STOP {
            break;
        }
        yaw_noise = rho * yaw_noise + (1.0 - rho * rho).sqrt() * sigma * normal(&mut rng);
        let turned = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw_noise) * clean.direction;
        let t = env.step(&Action {
            direction: turned,
            magnitude_m: clean.magnitude_m,
        })?;
        if t.done {
            break;
        }
        obs = t.observation;
    }
    if poses.is_empty() {
        return Ok(None);
    }
    let frames = Frames {
        steps: poses.len(),
        height: view_px,
        width: view_px,
        rgb,
        depth: Some(depth),
        semantic: None,
    };
    Ok(Some(PerturbedFlight {
        spec: spec.clone(),
        poses,
        labels,
        frames,
    }))
}

/// The id of `spec`'s perturbed demonstration.
pub(crate) fn perturbed_id(spec: &EpisodeSpec) -> String {
    format!("{}-perturbed", spec.id)
}

impl PerturbedFlight {
    /// Its views encoded by `encoder` (plain `device`): a corrected
    /// demonstration (`<id>-perturbed`).
    pub(crate) fn demo(
        &self,
        tokenizer: &InstructionTokenizer,
        encoder: &VisualEncoder,
        device: &burn::tensor::Device,
    ) -> Result<Demo> {
        let t = self.spec.target.position;
        Demo::corrected(
            &perturbed_id(&self.spec),
            tokenizer.encode(&self.spec.instruction)?,
            &self.poses,
            [t.x, t.y, t.z],
            EpisodeFeatures::encode(encoder, &self.frames, device, 8)?,
            &self.labels,
            &SampleConfig::default(),
        )
        .map(|d| d.with_phrase(spec_phrase(&self.spec)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use forefly_metrics::Split;
    use forefly_sim::{PlannerConfig, Purpose, WorldCache};

    fn cfg(sigma_deg: f64, seed: u64) -> PerturbConfig {
        PerturbConfig {
            sigma_deg,
            correlation: PERTURB_CORRELATION,
            max_deviation_m: 25.0,
            seed,
        }
    }

    #[test]
    fn noise_moves_the_flight_off_the_route_and_the_labels_stay_the_experts() {
        let mut worlds = WorldCache::new(PlannerConfig::default());
        let spec = worlds
            .episode(Split::Seen, Purpose::Train, 1)
            .expect("episode")
            .1;
        let dev = |f: &PerturbedFlight| {
            f.poses
                .iter()
                .map(|p| route_deviation_m(&spec.gt_path, p.position))
                .fold(0.0, f64::max)
        };
        // Without noise: the expert's own flight, ending with a stop near the goal.
        let clean = perturbed_flight(&spec, 16, &cfg(0.0, 0))
            .expect("flight")
            .expect("states");
        assert_eq!(clean.labels.last(), Some(&ActionLabel::STOP));
        assert!(dev(&clean) < 1.0, "{}", dev(&clean));
        let goal = spec.gt_path.last().expect("route");
        let end = clean.poses.last().expect("pose").position;
        assert!(
            (nalgebra::Point3::from(end) - goal).norm() < 1.0,
            "{end:?} vs {goal}"
        );
        // With noise: off the route, never past the bound, one label per state,
        // views for each, and the same flight again from the same seed.
        let noisy = perturbed_flight(&spec, 16, &cfg(20.0, 0))
            .expect("flight")
            .expect("states");
        assert!(dev(&noisy) > 2.0, "{}", dev(&noisy));
        assert!(dev(&noisy) <= 25.0);
        assert_eq!(noisy.labels.len(), noisy.poses.len());
        assert_eq!(noisy.frames.steps, noisy.poses.len());
        assert_eq!(noisy.frames.rgb.len(), noisy.poses.len() * 5 * 16 * 16 * 3);
        let again = perturbed_flight(&spec, 16, &cfg(20.0, 0))
            .expect("flight")
            .expect("states");
        assert_eq!(again.poses, noisy.poses);
        let other = perturbed_flight(&spec, 16, &cfg(20.0, 1))
            .expect("flight")
            .expect("states");
        assert_ne!(other.poses, noisy.poses);
        for l in &noisy.labels {
            let n = l.direction.iter().map(|x| x * x).sum::<f64>().sqrt();
            assert!((n - 1.0).abs() < 1e-9 && l.magnitude_m.is_finite(), "{l:?}");
        }
    }
}
