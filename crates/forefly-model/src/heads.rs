//! The action heads (Sec. 3.5, Table 5): the stage-1 MLP head, the
//! `DirectDualFuture` ablation, FGAR without the route-level bias, and FGAR.
//!
//! FGAR (Foresight-Guided Action Refinement):
//! ```text
//! C^p = Attn_p(H^a, Ẑ^p)                         proximal future enhancement
//! R^c = Attn_c(C^p, Ẑ^c)                         route-conditioned correction context
//! [γ, β] = φ_film(R^c);  T^p = (1 + γ) ⊙ C^p + β  asymmetric route-critical conditioning
//! B^c = φ_bias(Attn_b(sg(H^a), sg(Ẑ^c)))          read-only route-level guidance
//! â = φ_act(LN(H^a + T^p + B^c))
//! ```
//! The output is `(d̂, Δρ̂)`: a unit direction in the body frame and a
//! magnitude `>= 0` (softplus), from the mean over the action queries.

use burn::config::Config;
use burn::module::Module;
use burn::nn::attention::{MhaInput, MultiHeadAttention, MultiHeadAttentionConfig};
use burn::nn::{LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::tensor::activation::{gelu, softplus};
use burn::tensor::{Device, Tensor};

use crate::zero::zero_linear;

/// Which head (Table 5).
#[derive(Config, Debug, Copy, PartialEq, Eq)]
pub enum HeadVariant {
    /// `φ_act(LN(H^a))`: no foresight (stage 1 of training).
    Mlp,
    /// One cross-attention over `[Ẑ^p; Ẑ^c]`: `φ_act(LN(H^a + Attn(H^a, [Ẑ^p; Ẑ^c])))`.
    DirectDualFuture,
    /// FGAR without `B^c`.
    FgarNoBias,
    /// The full FGAR.
    Fgar,
}

/// How stage 2's head starts (Sec. 3.4: "in the second stage, FGAR is
/// restored"; the paper does not say from what).
#[derive(Config, Debug, Copy, PartialEq, Eq)]
pub enum HeadStart {
    /// Every part drawn afresh: the action decoder `φ_act(LN(·))` trained in
    /// stage 1 is thrown away, and the action loss starts over.
    Fresh,
    /// The stage-1 head's `LN` and `φ_act` kept, the foresight branches added
    /// with their last projections at zero (the output of `Attn_p`, `φ_film`,
    /// `φ_bias`): stage 2 starts from exactly the stage-1 action, and the
    /// branches grow from there (as zero-initialised residual branches do).
    Stage1Decoder,
}

/// An action: unit directions and magnitudes.
#[derive(Debug, Clone)]
pub struct ActionOutput {
    /// `[B, 3]`, unit norm.
    pub direction: Tensor<2>,
    /// `[B]`, `>= 0`, metres.
    pub magnitude: Tensor<1>,
}

/// Configuration of an action head.
#[derive(Config, Debug)]
pub struct ActionHeadConfig {
    /// Model width `d`.
    pub d_model: usize,
    /// Which head.
    pub variant: HeadVariant,
    /// Heads of each attention.
    #[config(default = 4)]
    pub n_heads: usize,
}

/// `φ_act`: `Linear -> GELU -> Linear(4)`.
#[derive(Module, Debug)]
pub struct ActionMlp {
    hidden: Linear,
    out: Linear,
}

impl ActionMlp {
    /// # Shapes
    /// - x: `[B, d]` -> direction `[B, 3]`, magnitude `[B]`
    pub fn forward(&self, x: Tensor<2>) -> ActionOutput {
        let a = self.out.forward(gelu(self.hidden.forward(x)));
        let [b, _] = a.dims();
        let dir = a.clone().narrow(1, 0, 3);
        let norm = dir.clone().square().sum_dim(1).sqrt().clamp_min(1e-6);
        ActionOutput {
            direction: dir / norm,
            magnitude: softplus(a.narrow(1, 3, 1), 1.0).reshape([b]),
        }
    }
}

/// An action head of any variant.
#[derive(Module, Debug)]
pub struct ActionHead {
    /// `Attn_p` (also the single attention of `DirectDualFuture`).
    attn_p: Option<MultiHeadAttention>,
    /// `Attn_c`.
    attn_c: Option<MultiHeadAttention>,
    /// `φ_film`: `d -> 2d`.
    film: Option<Linear>,
    /// `Attn_b`.
    attn_b: Option<MultiHeadAttention>,
    /// `φ_bias`.
    bias: Option<Linear>,
    norm: LayerNorm,
    act: ActionMlp,
}

impl ActionHeadConfig {
    /// Builds the head.
    pub fn init(&self, device: &Device) -> ActionHead {
        let d = self.d_model;
        let mha = || {
            MultiHeadAttentionConfig::new(d, self.n_heads)
                .with_dropout(0.0)
                .init(device)
        };
        let v = self.variant;
        let fgar = matches!(v, HeadVariant::Fgar | HeadVariant::FgarNoBias);
        ActionHead {
            attn_p: (v != HeadVariant::Mlp).then(mha),
            attn_c: fgar.then(mha),
            film: fgar.then(|| LinearConfig::new(d, 2 * d).init(device)),
            attn_b: (v == HeadVariant::Fgar).then(mha),
            bias: (v == HeadVariant::Fgar).then(|| LinearConfig::new(d, d).init(device)),
            norm: LayerNormConfig::new(d).init(device),
            act: ActionMlp {
                hidden: LinearConfig::new(d, d).init(device),
                out: LinearConfig::new(d, 4).init(device),
            },
        }
    }
}

impl ActionHeadConfig {
    /// This variant's head on `stage1`'s decoder ([`HeadStart::Stage1Decoder`]):
    /// `LN` and `φ_act` moved over from `stage1`, the projections closing the
    /// foresight branches at zero, the rest drawn from `device`'s generator.
    /// Its action equals `stage1`'s for any input until the branches train.
    pub fn init_on(&self, stage1: ActionHead, device: &Device) -> ActionHead {
        let d = self.d_model;
        let zeros = |d_out: usize| zero_linear(d, d_out, device);
        let mut head = self.init(device);
        if let Some(attn) = head.attn_p.as_mut() {
            attn.output = zeros(d);
        }
        if head.film.is_some() {
            head.film = Some(zeros(2 * d));
        }
        if head.bias.is_some() {
            head.bias = Some(zeros(d));
        }
        head.norm = stage1.norm;
        head.act = stage1.act;
        head
    }
}

fn attend(attn: &MultiHeadAttention, query: Tensor<3>, context: Tensor<3>) -> Tensor<3> {
    attn.forward(MhaInput::new(query, context.clone(), context))
        .context
}

impl ActionHead {
    /// The variant, read off the parts the head has.
    pub fn variant(&self) -> HeadVariant {
        match (&self.attn_p, &self.attn_c, &self.attn_b) {
            (None, _, _) => HeadVariant::Mlp,
            (Some(_), None, _) => HeadVariant::DirectDualFuture,
            (Some(_), Some(_), None) => HeadVariant::FgarNoBias,
            (Some(_), Some(_), Some(_)) => HeadVariant::Fgar,
        }
    }

    /// `B^c = φ_bias(Attn_b(sg(H^a), sg(Ẑ^c)))`: gradient reaches the branch's
    /// own weights, never its inputs. `None` for variants without it.
    ///
    /// # Shapes
    /// - h_a: `[B, N_a, d]`, z_c: `[B, N_c, d]` -> `[B, N_a, d]`
    pub fn route_bias(&self, h_a: Tensor<3>, z_c: Tensor<3>) -> Option<Tensor<3>> {
        let (attn, bias) = (self.attn_b.as_ref()?, self.bias.as_ref()?);
        Some(bias.forward(attend(attn, h_a.detach(), z_c.detach())))
    }

    /// The action from the action-query states and the two predicted latents.
    ///
    /// # Shapes
    /// - h_a: `[B, N_a, d]`, z_p: `[B, N_p, d]`, z_c: `[B, N_c, d]`
    ///   -> direction `[B, 3]`, magnitude `[B]`
    pub fn forward(&self, h_a: Tensor<3>, z_p: Tensor<3>, z_c: Tensor<3>) -> ActionOutput {
        let x = match (self.variant(), &self.attn_p, &self.attn_c, &self.film) {
            (HeadVariant::DirectDualFuture, Some(attn), _, _) => {
                h_a.clone() + attend(attn, h_a, Tensor::cat(vec![z_p, z_c], 1))
            }
            (
                HeadVariant::Fgar | HeadVariant::FgarNoBias,
                Some(attn_p),
                Some(attn_c),
                Some(film),
            ) => {
                let c_p = attend(attn_p, h_a.clone(), z_p);
                let r_c = attend(attn_c, c_p.clone(), z_c.clone());
                let gb = film.forward(r_c);
                let d = c_p.dims()[2];
                let (gamma, beta) = (gb.clone().narrow(2, 0, d), gb.narrow(2, d, d));
                let t_p = gamma.add_scalar(1.0) * c_p + beta;
                match self.route_bias(h_a.clone(), z_c) {
                    Some(b_c) => h_a + t_p + b_c,
                    None => h_a + t_p,
                }
            }
            _ => h_a,
        };
        let x = self.norm.forward(x);
        let [b, _, d] = x.dims();
        self.act.forward(x.mean_dim(1).reshape([b, d]))
    }
}
