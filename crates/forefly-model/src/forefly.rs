//! The assembled ForeFly network (Sec. 3.3-3.5, eq. `wam_factorization`):
//!
//! ```text
//! (H^p_{t+1}, H^c_{t+κ_t}, H^a_t) = f_θ(ℓ, e^traj_{<=t}, x_t ; Q̃^p_t, Q̃^c_t, Q^a)
//! Ẑ^p = g(H^p),  Ẑ^c = g(H^c)                     shared projection g
//! â_t = Φ_FGAR(H^a, Ẑ^p, Ẑ^c)
//! ```
//! The LLM reads `[instruction; trajectory; guidance?; current 5 x 17 view
//! tokens; Q̃^p; Q̃^c; Q^a]`. Visual tokens enter as `ψ` features (the encoder is
//! frozen, so a training loop caches them). The ablation switches of Tables 3
//! and 5 remove the proximal or route-critical branch, the priming, or swap
//! the head. The optional guidance token carries the navigation aids of the
//! TravelUAV closed loop the paper evaluates in (see
//! [`ForeFlyConfig::guidance_dims`]).

use burn::config::Config;
use burn::module::{Module, Param};
use burn::nn::{Initializer, Linear, LinearConfig};
use burn::tensor::{Bool, Device, Int, Tensor};

use crate::grounding::{DOWN_VIEW, Grounding, TargetGrounding, TargetGroundingConfig};
use crate::heads::{ActionHead, ActionHeadConfig, ActionOutput, HeadStart, HeadVariant};
use crate::llama::Llama;
use crate::llama_config::LlamaConfig;
use crate::priming::{ForesightQueries, ForesightQueriesConfig};
use crate::trajectory::{TrajectoryEncoder, TrajectoryEncoderConfig};
use crate::visual::{TOKENS_PER_VIEW, VisualEncoder, VisualEncoderConfig};

/// Everything that defines a ForeFly network.
#[derive(Config, Debug)]
pub struct ForeFlyConfig {
    /// The LLM.
    pub llm: LlamaConfig,
    /// The visual encoder `ψ` (its `d_model` must equal the LLM's).
    pub visual: VisualEncoderConfig,
    /// Positions kept by the trajectory encoder.
    #[config(default = 16)]
    pub trajectory_points: usize,
    /// `N_p = N_c` (paper: 17).
    #[config(default = 17)]
    pub n_foresight: usize,
    /// `N_a`.
    #[config(default = 4)]
    pub n_action_queries: usize,
    /// Proximal foresight on (Table 3).
    #[config(default = true)]
    pub proximal: bool,
    /// Route-critical foresight on (Table 3).
    #[config(default = true)]
    pub route_critical: bool,
    /// Query priming on (Table 3).
    #[config(default = true)]
    pub priming: bool,
    /// The action head (Table 5).
    #[config(default = "HeadVariant::Fgar")]
    pub head: HeadVariant,
    /// Width of the guidance vector embedded as one extra token after the
    /// trajectory (0: no token). TravelUAV's closed loop, where the paper's
    /// numbers come from, gives its model the start-to-target direction (its
    /// history is expressed in a frame whose `x` axis points at the target),
    /// the current position in that frame, and its assistant's "landing"
    /// notice when a detector sees the target; the training crate builds
    /// that vector.
    #[config(default = 0)]
    pub guidance_dims: usize,
    /// A probe on the action queries' states that predicts whether the
    /// target is below the UAV (a training-only auxiliary output: the
    /// policy's inputs stay the instruction, views, memories and aids; see
    /// [`ForeFlyOutput::target_logit`]). `false`: no probe, as before issue
    /// 17. Not with [`ForeFlyConfig::grounding`], whose logit takes its place.
    #[config(default = false)]
    pub target_probe: bool,
    /// The target grounding head ([`TargetGrounding`]): a learned detector
    /// of the instruction's object in the down view, trained on the
    /// target-below label, whose output the action head reads (see
    /// [`ForeFlyOutput::grounding`]). It reads the encoder's presence head,
    /// so `visual.pair_labels` must be a multiple of
    /// [`ForeFlyConfig::grounding_colours`]. `false`: none, as before issue 17.
    #[config(default = false)]
    pub grounding: bool,
    /// Colours of the presence head's (class, colour) pairs (the built-in
    /// world's palette has 8).
    #[config(default = 8)]
    pub grounding_colours: usize,
    /// The token id of each class's word, in the presence head's class
    /// order: the grounding head then reads the class with a
    /// [`crate::WordPointer`] (an open vocabulary). Empty: its linear head,
    /// as before (checkpoints of either kind load).
    #[config(default = "Vec::new()")]
    pub grounding_class_words: Vec<u32>,
    /// The same for the colours, in the palette's order.
    #[config(default = "Vec::new()")]
    pub grounding_colour_words: Vec<u32>,
    /// Whether the action also reads the grounding head's score of each
    /// down-view token (where the named object is, not only whether it is
    /// in view: [`TargetGroundingConfig::cell_map`]). `false`: as before.
    #[config(default = false)]
    pub grounding_cells: bool,
}

impl ForeFlyConfig {
    /// For tests: seconds on a CPU.
    pub fn tiny() -> Self {
        let llm = LlamaConfig::new(512, 32, 2, 4, 2, 64, 8).with_max_seq_len(512);
        Self::new(llm, VisualEncoderConfig::new(48, 12, 32, 1, 2, 32))
    }

    /// For CPU training in minutes.
    pub fn small() -> Self {
        let llm = LlamaConfig::new(2048, 128, 4, 4, 2, 352, 32).with_max_seq_len(512);
        Self::new(llm, VisualEncoderConfig::new(48, 12, 96, 2, 4, 128))
    }

    /// The paper's dimensions: LLaMA-2-7B / Vicuna-7B and an EVA-ViT-G-sized
    /// encoder (1408 wide, 40 layers, 16 heads, 14-pixel patches on 224 px).
    /// Too large to construct on a CPU machine; nothing here builds it.
    pub fn paper() -> Self {
        Self::new(
            LlamaConfig::llama2_7b(),
            VisualEncoderConfig::new(224, 14, 1408, 40, 16, 4096),
        )
    }

    /// The head the network gets: the configured one when a foresight
    /// branch is on, else the MLP head (Table 3's rows without foresight have
    /// no latents for FGAR to read).
    pub fn effective_head(&self) -> HeadVariant {
        if self.proximal || self.route_critical {
            self.head
        } else {
            HeadVariant::Mlp
        }
    }

    /// Checks every dimension against its bound (docs/limits.md) and that
    /// the network fits in this process's memory `copies` times (1 to
    /// build it; training holds the weights, their gradients and two Adam
    /// moments, 4), before anything is allocated.
    pub fn check_size(&self, copies: u32) -> crate::Result<()> {
        self.llm.check().map_err(|e| match e {
            crate::ModelError::InvalidConfig { field, reason } => {
                crate::ModelError::InvalidConfig {
                    field: format!("llm.{field}"),
                    reason,
                }
            }
            other => other,
        })?;
        let v = &self.visual;
        for (field, value) in [
            ("trajectory_points", self.trajectory_points),
            ("n_foresight", self.n_foresight),
            ("n_action_queries", self.n_action_queries),
            ("guidance_dims", self.guidance_dims),
            ("visual.channels", v.channels),
            ("visual.image_size", v.image_size),
            ("visual.d_vit", v.d_vit),
            ("visual.n_layers", v.n_layers),
            ("visual.n_heads", v.n_heads),
            ("visual.n_views", v.n_views),
        ] {
            crate::budget::check_dimension(field, value)?;
        }
        let bytes = self
            .parameter_bytes()
            .saturating_mul(u128::from(copies.max(1)));
        crate::budget::check_fits("model config", bytes)
    }

    /// Bytes of the f32 parameters (and RoPE tables) of the network:
    /// the LLM, the visual encoder, and the heads and queries (saturating).
    pub fn parameter_bytes(&self) -> u128 {
        let u = |x: usize| x as u128;
        let v = &self.visual;
        let (dv, d) = (u(v.d_vit), u(self.llm.d_model));
        let grid = u(v.image_size / v.patch_size.max(1));
        // Patch embedding, positions, 12 d^2 per ViT layer (attention 4 d^2,
        // MLP 8 d^2), projection, view embeddings.
        let visual = u(v.channels)
            .saturating_mul(u(v.patch_size).saturating_pow(2))
            .saturating_add(grid.saturating_pow(2).saturating_add(2))
            .saturating_mul(dv)
            .saturating_add(
                dv.saturating_pow(2)
                    .saturating_mul(12)
                    .saturating_mul(u(v.n_layers)),
            )
            .saturating_add(dv.saturating_mul(d))
            .saturating_add(u(v.n_views).saturating_mul(d));
        // Trajectory encoder, queries, guidance, g and the head: a few
        // d x d matrices and d-wide rows.
        let rows = u(self.trajectory_points)
            .saturating_add(u(self.n_foresight).saturating_mul(2))
            .saturating_add(u(self.n_action_queries))
            .saturating_add(u(self.guidance_dims));
        let heads = rows
            .saturating_mul(d)
            .saturating_add(d.saturating_pow(2).saturating_mul(8));
        self.llm
            .parameter_bytes()
            .saturating_add(crate::budget::f32_bytes(visual.saturating_add(heads)))
    }

    /// Builds the network (after [`ForeFlyConfig::check_size`] with 1).
    pub fn init(&self, device: &Device) -> crate::Result<ForeFly> {
        self.check_size(1)?;
        let d = self.llm.d_model;
        if self.visual.d_model != d {
            return Err(crate::ModelError::InvalidConfig {
                field: "visual.d_model".into(),
                reason: format!("{} must equal llm.d_model {d}", self.visual.d_model),
            });
        }
        let init = Initializer::Normal {
            mean: 0.0,
            std: 0.02,
        };
        let head = self.effective_head();
        let (pairs, colours) = (self.visual.grounding_pairs(), self.grounding_colours);
        if self.grounding && self.target_probe {
            return Err(crate::ModelError::InvalidConfig {
                field: "target_probe".into(),
                reason: "the grounding head's logit is the target-below output: choose one".into(),
            });
        }
        if self.grounding && (colours == 0 || pairs == 0 || !pairs.is_multiple_of(colours)) {
            return Err(crate::ModelError::InvalidConfig {
                field: "visual.pair_labels".into(),
                reason: format!(
                    "{pairs} must be a positive multiple of grounding_colours {colours} for the grounding head"
                ),
            });
        }
        let words = [
            (
                "grounding_class_words",
                self.grounding_class_words.len(),
                pairs / colours.max(1),
            ),
            (
                "grounding_colour_words",
                self.grounding_colour_words.len(),
                colours,
            ),
        ];
        for (field, given, want) in words {
            if self.grounding && given != 0 && given != want {
                return Err(crate::ModelError::InvalidConfig {
                    field: field.into(),
                    reason: format!("{given} words for {want} answers"),
                });
            }
        }
        Ok(ForeFly {
            llm: self.llm.init(device)?,
            visual: self.visual.init(device)?.frozen(),
            trajectory: TrajectoryEncoderConfig::new(d)
                .with_max_points(self.trajectory_points)
                .init(device),
            queries: ForesightQueriesConfig::new(d)
                .with_n_proximal(self.n_foresight)
                .with_n_route(self.n_foresight)
                .with_priming(self.priming)
                .init(device),
            guidance: (self.guidance_dims > 0)
                .then(|| LinearConfig::new(self.guidance_dims, d).init(device)),
            action_queries: init.init([self.n_action_queries, d], device),
            g: LinearConfig::new(d, d).init(device),
            head: ActionHeadConfig::new(d, head).init(device),
            target_probe: self
                .target_probe
                .then(|| LinearConfig::new(d, 1).init(device)),
            grounding: self.grounding.then(|| {
                TargetGroundingConfig::new(d, pairs / colours.max(1), colours)
                    .with_class_words(self.grounding_class_words.clone())
                    .with_colour_words(self.grounding_colour_words.clone())
                    .with_cell_map(self.grounding_cells)
                    .with_tokens(TOKENS_PER_VIEW)
                    .init(device)
            }),
            proximal: self.proximal,
            route_critical: self.route_critical,
        })
    }
}

/// One batch of model inputs (`B` samples).
#[derive(Debug, Clone)]
pub struct ForeFlyInput {
    /// Instruction token ids `[B, L_i]`, and padding `[B, L_i]` (`true` = pad).
    pub instruction: Tensor<2, Int>,
    /// Instruction padding.
    pub instruction_pad: Tensor<2, Bool>,
    /// Body-frame trajectory points `[B, K, 3]` and padding `[B, K]`.
    pub trajectory: Tensor<3>,
    /// Trajectory padding.
    pub trajectory_pad: Tensor<2, Bool>,
    /// `ψ(o_t)` of the five current views, `[B, 5 * 17, d]`.
    pub views: Tensor<3>,
    /// Recent memory `[B, R * 17, d]` and padding.
    pub recent: Tensor<3>,
    /// Recent-memory padding.
    pub recent_pad: Tensor<2, Bool>,
    /// Route memory (global tokens of `A_t`) `[B, A, d]` and padding.
    pub route: Tensor<3>,
    /// Route-memory padding.
    pub route_pad: Tensor<2, Bool>,
    /// Guidance vectors `[B, G]` (`G` = [`ForeFlyConfig::guidance_dims`]);
    /// ignored by a network without guidance. A network with guidance given
    /// `None` embeds a zero vector.
    pub guidance: Option<Tensor<2>>,
    /// The pixel detector's pair scores of the current down view,
    /// `[B, 17, L * K]` ([`VisualEncoder::detector_pairs`], computed with
    /// `ψ`'s features); the grounding head reads them in place of the
    /// presence head's. `None`: the presence head's, from `views`.
    pub down_pairs: Option<Tensor<3>>,
}

/// The network's predictions.
#[derive(Debug, Clone)]
pub struct ForeFlyOutput {
    /// `Ẑ^p = g(H^p)`, `[B, N_p, d]` (zeros when the branch is off).
    pub z_proximal: Tensor<3>,
    /// `Ẑ^c = g(H^c)`, `[B, N_c, d]` (zeros when the branch is off).
    pub z_route: Tensor<3>,
    /// The action.
    pub action: ActionOutput,
    /// The logit that the target is below the UAV (inside the down camera's
    /// view), `[B]`: the target probe's (read only by the training loss) or
    /// the grounding head's (read by the action too); `None` with neither.
    pub target_logit: Option<Tensor<1>>,
    /// What the grounding head says: its logit that the instruction's
    /// object is below the UAV (inside the down camera's view) and the class
    /// and colour it read; `None` without the head. The action reads the
    /// logit (without gradient); the training loss fits it to the
    /// target-below label.
    pub grounding: Option<Grounding>,
}

/// The ForeFly network.
#[derive(Module, Debug)]
pub struct ForeFly {
    /// `f_θ`.
    pub llm: Llama,
    /// `ψ`, frozen.
    pub visual: VisualEncoder,
    /// `e^traj`.
    pub trajectory: TrajectoryEncoder,
    /// Embeds the guidance vector (`None`: no guidance token).
    pub guidance: Option<Linear>,
    /// `Q^p`, `Q^c` and their priming.
    pub queries: ForesightQueries,
    /// `Q^a`, `[N_a, d]`.
    pub action_queries: Param<Tensor<2>>,
    /// The shared projection `g`.
    pub g: Linear,
    /// The action head.
    pub head: ActionHead,
    /// The target probe (`None`: none), reading the mean of the action
    /// queries' states.
    pub target_probe: Option<Linear>,
    /// The target grounding head (`None`: none).
    pub grounding: Option<TargetGrounding>,
    proximal: bool,
    route_critical: bool,
}

impl ForeFly {
    /// The query priming started closed
    /// ([`ForesightQueries::with_priming_closed`]): the foresight queries
    /// enter the LLM unprimed until the priming attentions train.
    pub fn with_priming_closed(mut self, device: &Device) -> Self {
        self.queries = self.queries.with_priming_closed(device);
        self
    }

    /// Stage 2 of Sec. 3.4 begins from the stage-1 network (trained with the
    /// MLP head): the head of `config`'s [`ForeFlyConfig::effective_head`]
    /// replaces the MLP head, started as `start` says (new parts drawn from
    /// `device`'s generator); when that head is the MLP head, the stage-1
    /// head is kept.
    pub fn with_stage2_head(
        mut self,
        config: &ForeFlyConfig,
        start: HeadStart,
        device: &Device,
    ) -> Self {
        let head = ActionHeadConfig::new(config.llm.d_model, config.effective_head());
        if head.variant != HeadVariant::Mlp {
            self.head = match start {
                HeadStart::Fresh => head.init(device),
                HeadStart::Stage1Decoder => head.init_on(self.head, device),
            };
        }
        self
    }

    /// # Shapes
    /// See [`ForeFlyInput`] and [`ForeFlyOutput`].
    pub fn forward(&self, x: ForeFlyInput) -> ForeFlyOutput {
        let device = x.views.device();
        let [b, _, d] = x.views.dims();
        let (qp, qc) = self
            .queries
            .forward(x.recent, x.recent_pad, x.route, x.route_pad);
        let (np, nc) = (qp.dims()[1], qc.dims()[1]);
        let qa = self.action_queries.val().unsqueeze::<3>().repeat_dim(0, b);
        let na = qa.dims()[1];
        let ids = x.instruction.clone();
        let mut parts = vec![
            self.llm.embed(x.instruction),
            self.trajectory
                .forward(x.trajectory, x.trajectory_pad.clone()),
            x.views.clone(),
        ];
        let l_i = x.instruction_pad.dims()[1];
        let instruction_pad = x.instruction_pad.clone();
        let mut pads = vec![x.instruction_pad, x.trajectory_pad];
        if let Some(lin) = &self.guidance {
            let g = x
                .guidance
                .unwrap_or_else(|| Tensor::zeros([b, lin.weight.dims()[0]], &device));
            parts.insert(2, lin.forward(g).unsqueeze_dim::<3>(1));
            pads.push(Tensor::full([b, 1], false, &device));
        }
        pads.push(Tensor::<2, Bool>::full(
            [b, x.views.dims()[1]],
            false,
            &device,
        ));
        if self.proximal {
            parts.push(qp);
            pads.push(Tensor::full([b, np], false, &device));
        }
        if self.route_critical {
            parts.push(qc);
            pads.push(Tensor::full([b, nc], false, &device));
        }
        parts.push(qa);
        pads.push(Tensor::full([b, na], false, &device));
        let seq = Tensor::cat(parts, 1);
        let l = seq.dims()[1];
        let h = self.llm.forward_embeddings(seq, Some(Tensor::cat(pads, 1)));
        // Queries sit at the end: [..., Q^p?, Q^c?, Q^a].
        let mut h_a = h.clone().narrow(1, l - na, na);
        let mut end = l - na;
        let z_route = if self.route_critical {
            end -= nc;
            self.g.forward(h.clone().narrow(1, end, nc))
        } else {
            Tensor::zeros([b, nc, d], &device)
        };
        let z_proximal = if self.proximal {
            end -= np;
            self.g.forward(h.clone().narrow(1, end, np))
        } else {
            Tensor::zeros([b, np, d], &device)
        };
        let down_pairs = x.down_pairs;
        let grounding = self.grounding.as_ref().and_then(|g| {
            let pairs = match down_pairs {
                Some(p) => p,
                None => {
                    let down =
                        x.views
                            .clone()
                            .narrow(1, DOWN_VIEW * TOKENS_PER_VIEW, TOKENS_PER_VIEW);
                    self.visual.pair_logits(down, Some(DOWN_VIEW))?
                }
            };
            let out = g.forward(h.clone().narrow(1, 0, l_i), ids, instruction_pad, pairs);
            h_a = h_a.clone() + g.embed(&out);
            Some(out)
        });
        let target_logit = match (&grounding, &self.target_probe) {
            (Some(g), _) => Some(g.logit.clone()),
            (None, Some(p)) => Some(p.forward(h_a.clone().mean_dim(1)).reshape([b])),
            (None, None) => None,
        };
        let action = self.head.forward(h_a, z_proximal.clone(), z_route.clone());
        ForeFlyOutput {
            z_proximal,
            z_route,
            action,
            target_logit,
            grounding,
        }
    }
}
