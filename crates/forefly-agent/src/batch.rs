//! Model inputs and training targets of a set of samples (appendix A.1-A.3):
//! the instruction, the trajectory, the five current views, the
//! recent memory (front-view tokens of `M_t^p`), the route memory (front-view
//! global tokens of `A_t`), the latent targets `ψ(o_{t+1})` and
//! `ψ(o_{a_t^+})` (front view, 17 tokens), the action label, and the
//! guidance vector when the shape asks for it ([`crate::guidance`]). Inputs read
//! only frames `<= t` ([`Sample::input_frames`]); targets are the only future.
//!
//! The history and the action label are expressed in the frame of
//! [`BatchShape::frame_yaw`]: with the guidance token, TravelUAV's
//! target-aligned start frame (`x` horizontally from the start towards the
//! target, [`start_bearing`]), in which its model reads the history and
//! predicts waypoints; without it, the body frame of the current pose (the
//! paper's convention, where the instruction and views are all there is).
//! The views are always the body-mounted cameras'; the guidance's bearing
//! entries say how the body is turned in the target frame.

use burn::tensor::{Device, Int, Tensor, TensorData};
use forefly_data::{Sample, VIEWS};
use forefly_model::{
    ForeFly, ForeFlyConfig, ForeFlyInput, TOKENS_PER_VIEW, TrajectoryEncoder, body_frame_history,
};

use crate::clearance::{CLEARANCE_DIMS, clearance_in_frame};
use crate::error::{AgentError, Result};
use crate::features::EpisodeFeatures;
use crate::guidance::{
    GUIDANCE_DIMS, GuidanceConfig, LandingNotice, guidance, rotate_yaw, start_bearing,
};

/// What a batch needs of one demonstration.
#[derive(Debug, Clone, Copy)]
pub struct EpisodeView<'a> {
    /// Instruction token ids.
    pub tokens: &'a [u32],
    /// Positions `p_0..p_{T-1}` (metres, z up).
    pub positions: &'a [[f64; 3]],
    /// Yaw of every state (radians).
    pub yaws: &'a [f64],
    /// Centre of the target object (metres): read by the guidance only.
    pub target: [f64; 3],
    /// `ψ` of every frame.
    pub features: &'a EpisodeFeatures,
    /// The target's class and colour, as the grounding head's labels
    /// (`None`: not known, e.g. TravelUAV's objects, or a flight).
    pub phrase: Option<TargetPhrase>,
}

/// A target's (class, colour) in the vocabulary of the encoder's presence
/// head ([`forefly_model::VisualEncoder::pair_logits`]): pair label
/// `class * colours + colour`. A training label only.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct TargetPhrase {
    /// Class index among the head's classes.
    pub class: usize,
    /// Colour index among its colours.
    pub colour: usize,
}

/// Inputs and targets of `B` samples.
#[derive(Debug, Clone)]
pub struct TrainBatch {
    /// Model inputs.
    pub input: ForeFlyInput,
    /// `ψ(o_{t+1})`, front view, `[B, 17, d]` (zeros at terminal samples).
    pub target_proximal: Tensor<3>,
    /// `ψ(o_{a_t^+})`, front view, `[B, 17, d]` (zeros at terminal samples).
    pub target_route: Tensor<3>,
    /// 1 where the sample has latent targets, `[B]`.
    pub has_targets: Tensor<1>,
    /// Label direction (in the frame of [`BatchShape::frame_yaw`]), `[B, 3]`.
    pub direction: Tensor<2>,
    /// Label magnitude, metres, `[B]`.
    pub magnitude: Tensor<1>,
    /// 1 where the target is inside the down camera's view (the ideal
    /// detector, [`crate::LandingNotice::Ideal`]'s entry), else 0, `[B]`: the
    /// grounding head's label, whatever the network's landing-notice level.
    pub target_below: Tensor<1>,
    /// The target's class, one-hot `[B, C]` (a zero row where not known);
    /// `None` for a network without the grounding head.
    pub target_class: Option<Tensor<2>>,
    /// The target's colour, one-hot `[B, K]`, likewise.
    pub target_colour: Option<Tensor<2>>,
}

impl TrainBatch {
    /// Runs `model` on the inputs; its outputs beside the targets.
    pub fn forward(self, model: &forefly_model::ForeFly) -> forefly_losses::LossBatch {
        let out = model.forward(self.input);
        forefly_losses::LossBatch {
            z_proximal: out.z_proximal,
            target_proximal: self.target_proximal,
            z_route: out.z_route,
            target_route: self.target_route,
            has_targets: self.has_targets,
            direction: out.action.direction,
            target_direction: self.direction,
            magnitude: out.action.magnitude,
            target_magnitude: self.magnitude,
            target_below: Some(self.target_below),
            target_logit: out.target_logit,
            class_logits: out.grounding.as_ref().map(|g| g.class_logits.clone()),
            colour_logits: out.grounding.map(|g| g.colour_logits),
            target_class: self.target_class,
            target_colour: self.target_colour,
        }
    }
}

/// Limits of a batch's variable-length parts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BatchShape {
    /// Recent frames `R` (memory of `R * 17` tokens).
    pub recent: usize,
    /// Instruction tokens kept.
    pub max_instruction: usize,
    /// The padding token id.
    pub pad_id: u32,
    /// Build the guidance vectors (for a network with `guidance_dims` of
    /// [`LandingNotice::dims`]); `None`: no guidance.
    pub guidance: Option<GuidanceConfig>,
    /// The guidance vectors end with the [`CLEARANCE_DIMS`] clearance
    /// entries of each state ([`clearance_in_frame`]); only with guidance.
    pub clearance: bool,
    /// Classes and colours of the grounding head's labels (`None`: a
    /// network without the head; the batch then has no phrase labels).
    pub phrase: Option<[usize; 2]>,
}

impl BatchShape {
    /// The contract between training and flying a network whose guidance
    /// token reads `guidance_dims` values: the paper's `R = 5` recent frames,
    /// instructions cut at 64 tokens, `<pad>` = 0, and the guidance vectors of
    /// the built-in cameras when the network has the token. Training batches
    /// and closed-loop flights both take their shape from here, so they
    /// cannot drift apart.
    pub fn for_guidance_dims(guidance_dims: usize) -> Result<Self> {
        let decode = |dims: usize| LandingNotice::for_dims(dims);
        let (guidance, clearance) = match guidance_dims {
            0 => (None, false),
            got => match (
                decode(got),
                got.checked_sub(CLEARANCE_DIMS).and_then(decode),
            ) {
                (Some(landing), _) => (Some(landing), false),
                (None, Some(landing)) => (Some(landing), true),
                (None, None) => {
                    return Err(AgentError::GuidanceDims {
                        got,
                        expected: GUIDANCE_DIMS,
                        clearance: CLEARANCE_DIMS,
                    });
                }
            },
        };
        Ok(Self {
            recent: 5,
            max_instruction: 64,
            pad_id: 0,
            guidance: guidance.map(|landing| GuidanceConfig {
                landing,
                ..GuidanceConfig::default()
            }),
            clearance,
            phrase: None,
        })
    }

    /// The width of the guidance vectors of this shape (0: none).
    pub fn guidance_dims(&self) -> usize {
        self.guidance.as_ref().map_or(0, |g| {
            g.dims() + if self.clearance { CLEARANCE_DIMS } else { 0 }
        })
    }

    /// Refuses an episode whose features lack what this shape reads (the
    /// clearance of frames without depth), before any batch of it is made.
    pub fn check(&self, episode: &EpisodeView<'_>, name: &str) -> Result<()> {
        let last = episode.features.steps().saturating_sub(1);
        if self.guidance.is_some() && self.clearance && episode.features.clearance(last).is_none() {
            return Err(AgentError::MissingClearance {
                episode: name.to_owned(),
            });
        }
        Ok(())
    }

    /// The yaw (radians) of the frame the history and the actions of state
    /// `t` of `episode` are expressed in: the target-aligned start frame
    /// with the guidance token, the body frame of state `t` without.
    pub fn frame_yaw(&self, episode: &EpisodeView<'_>, t: usize) -> f64 {
        match (&self.guidance, episode.positions.first()) {
            (Some(_), Some(&start)) => start_bearing(start, episode.target),
            _ => episode.yaws[t],
        }
    }

    /// A body-frame vector of state `t` in the frame of [`BatchShape::frame_yaw`].
    pub fn body_to_frame(&self, episode: &EpisodeView<'_>, t: usize, v: [f64; 3]) -> [f64; 3] {
        rotate_yaw(v, episode.yaws[t] - self.frame_yaw(episode, t))
    }

    /// A vector in the frame of [`BatchShape::frame_yaw`] in the body frame
    /// of state `t` (what the world's kinematics take).
    pub fn frame_to_body(&self, episode: &EpisodeView<'_>, t: usize, v: [f64; 3]) -> [f64; 3] {
        rotate_yaw(v, self.frame_yaw(episode, t) - episode.yaws[t])
    }

    /// [`BatchShape::for_guidance_dims`] of a network's configuration.
    pub fn for_config(config: &ForeFlyConfig) -> Result<Self> {
        let colours = config.grounding_colours.max(1);
        Ok(Self {
            phrase: config
                .grounding
                .then_some([config.visual.grounding_pairs() / colours, colours]),
            ..Self::for_guidance_dims(config.guidance_dims)?
        })
    }

    /// [`BatchShape::for_guidance_dims`] of a built network (the width its
    /// guidance token's projection reads).
    pub fn for_model(model: &ForeFly) -> Result<Self> {
        let dims = model.guidance.as_ref().map_or(0, |l| l.weight.dims()[0]);
        Ok(Self {
            phrase: model
                .grounding
                .as_ref()
                .map(|g| [g.class.weight.dims()[1], g.colour.weight.dims()[1]]),
            ..Self::for_guidance_dims(dims)?
        })
    }
}

/// Builds the batch of `items` (`(episode, sample)` pairs).
///
/// # Shapes
/// See [`ForeFlyInput`] and [`TrainBatch`]; `L_i` is the longest kept
/// instruction, `A` the largest route memory (at least 1, padded).
pub fn make_batch(
    items: &[(EpisodeView<'_>, &Sample)],
    trajectory: &TrajectoryEncoder,
    shape: BatchShape,
    device: &Device,
) -> TrainBatch {
    let b = items.len();
    let d = items.first().map_or(0, |(e, _)| e.features.d());
    let tok = TOKENS_PER_VIEW;
    let views_len = VIEWS.len() * tok;

    let instr: Vec<&[u32]> = items
        .iter()
        .map(|(e, _)| &e.tokens[..e.tokens.len().min(shape.max_instruction.max(1))])
        .collect();
    let l_i = instr.iter().map(|t| t.len()).max().unwrap_or(0).max(1);
    let a_max = items
        .iter()
        .map(|(_, s)| s.route.len())
        .max()
        .unwrap_or(0)
        .max(1);
    let r_len = shape.recent.max(1) * tok;

    let (mut ids, mut ids_pad) = (Vec::with_capacity(b * l_i), Vec::with_capacity(b * l_i));
    let mut views = Vec::with_capacity(b * views_len * d);
    let (mut recent, mut recent_pad) = (Vec::with_capacity(b * r_len * d), Vec::new());
    let (mut route, mut route_pad) = (Vec::with_capacity(b * a_max * d), Vec::new());
    let (mut tp, mut tc) = (
        Vec::with_capacity(b * tok * d),
        Vec::with_capacity(b * tok * d),
    );
    let (mut has, mut dir, mut mag) = (Vec::new(), Vec::new(), Vec::new());
    let mut histories = Vec::with_capacity(b);
    let mut guide = Vec::with_capacity(b * GUIDANCE_DIMS);
    let mut below = Vec::with_capacity(b);
    let [classes, colours] = shape.phrase.unwrap_or([0, 0]);
    let (mut one_class, mut one_colour) = (vec![0f32; b * classes], vec![0f32; b * colours]);
    let detector = GuidanceConfig::default();
    // The pixel detector's pair scores, where every item's features carry
    // them (a batch mixing features with and without reads none).
    let pairs = items.first().map_or(0, |(e, _)| e.features.pairs());
    let pairs = if items.iter().all(|(e, _)| e.features.pairs() == pairs) {
        pairs
    } else {
        0
    };
    let mut down = Vec::with_capacity(b * tok * pairs);

    for (i, ((e, s), text)) in items.iter().zip(&instr).enumerate() {
        if let Some(p) = e.phrase.filter(|p| p.class < classes && p.colour < colours) {
            one_class[i * classes + p.class] = 1.0;
            one_colour[i * colours + p.colour] = 1.0;
        }
        for j in 0..l_i {
            ids.push(i64::from(text.get(j).copied().unwrap_or(shape.pad_id)));
            ids_pad.push(j >= text.len());
        }
        views.extend_from_slice(e.features.frame(s.t));
        if let Some(p) = e.features.down_pairs(s.t) {
            down.extend_from_slice(p);
        }
        // Recent memory: the newest `R` frames of M_t^p, oldest first, padding after.
        let kept = &s.recent[s.recent.len().saturating_sub(shape.recent.max(1))..];
        for &f in kept {
            recent.extend_from_slice(e.features.view(f, 0));
        }
        recent.resize(recent.len() + (r_len - kept.len() * tok) * d, 0.0);
        recent_pad.extend((0..r_len).map(|j| j >= kept.len() * tok));
        for &f in &s.route {
            route.extend_from_slice(e.features.global(f));
        }
        route.resize(route.len() + (a_max - s.route.len()) * d, 0.0);
        route_pad.extend((0..a_max).map(|j| j >= s.route.len()));
        let zeros = vec![0.0; tok * d];
        tp.extend_from_slice(
            s.proximal_target
                .map_or(&zeros[..], |f| e.features.view(f, 0)),
        );
        tc.extend_from_slice(s.route_target.map_or(&zeros[..], |f| e.features.view(f, 0)));
        has.push(if s.is_terminal() { 0.0f32 } else { 1.0 });
        dir.extend(
            shape
                .body_to_frame(e, s.t, s.action.direction)
                .iter()
                .map(|&v| v as f32),
        );
        mag.push(s.action.magnitude_m as f32);
        let g = guidance(
            e.positions[0],
            e.target,
            e.positions[s.t],
            e.yaws[s.t],
            shape.guidance.as_ref().unwrap_or(&detector),
        );
        if let Some(cfg) = &shape.guidance {
            guide.extend_from_slice(&g[..cfg.dims()]);
            if shape.clearance {
                // Checked by `BatchShape::check`; all free where absent.
                let c = e.features.clearance(s.t).unwrap_or(&[]);
                let turn = shape.frame_yaw(e, s.t) - e.yaws[s.t];
                guide.extend_from_slice(&clearance_in_frame(c, turn));
            }
        }
        below.push(g[GUIDANCE_DIMS - 1]);
        histories.push(body_frame_history(
            &e.positions[..s.t],
            e.positions[s.t],
            shape.frame_yaw(e, s.t),
            trajectory.max_points(),
        ));
    }
    let (traj, traj_pad) = trajectory.batch(&histories, device);
    let f3 =
        |v: Vec<f32>, dims: [usize; 3]| Tensor::<3>::from_data(TensorData::new(v, dims), device);
    let m2 = |v: Vec<bool>, dims: [usize; 2]| forefly_model::mask(&v, dims, device);
    TrainBatch {
        input: ForeFlyInput {
            instruction: Tensor::<2, Int>::from_data(TensorData::new(ids, [b, l_i]), device),
            instruction_pad: m2(ids_pad, [b, l_i]),
            trajectory: traj,
            trajectory_pad: traj_pad,
            views: f3(views, [b, views_len, d]),
            recent: f3(recent, [b, r_len, d]),
            recent_pad: m2(recent_pad, [b, r_len]),
            route: f3(route, [b, a_max, d]),
            route_pad: m2(route_pad, [b, a_max]),
            guidance: shape.guidance.map(|_| {
                Tensor::<2>::from_data(TensorData::new(guide, [b, shape.guidance_dims()]), device)
            }),
            down_pairs: (pairs > 0).then(|| f3(down, [b, tok, pairs])),
        },
        target_proximal: f3(tp, [b, tok, d]),
        target_route: f3(tc, [b, tok, d]),
        has_targets: Tensor::from_data(TensorData::new(has, [b]), device),
        direction: Tensor::from_data(TensorData::new(dir, [b, 3]), device),
        magnitude: Tensor::from_data(TensorData::new(mag, [b]), device),
        target_below: Tensor::from_data(TensorData::new(below, [b]), device),
        target_class: shape
            .phrase
            .map(|_| Tensor::from_data(TensorData::new(one_class, [b, classes]), device)),
        target_colour: shape
            .phrase
            .map(|_| Tensor::from_data(TensorData::new(one_colour, [b, colours]), device)),
    }
}
