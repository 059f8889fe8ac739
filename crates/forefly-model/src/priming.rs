//! Dual-memory foresight query priming (Sec. 3.3): learnable proximal and
//! route-critical queries attend to their memories before the LLM.
//!
//! ```text
//! Q̃^p = Q^p + Attn_p(Q^p, M^p)     M^p: R frames x 17 tokens of the recent memory
//! Q̃^c = Q^c + Attn_c(Q^c, M^c)     M^c: the global tokens of the route memory A_t
//! ```
//! Memories come padded to a batch-wide length with a mask (`true` = padding);
//! padded slots never receive attention. With priming off (Table 3) the
//! queries enter the LLM unprimed.

use burn::config::Config;
use burn::module::{Module, Param};
use burn::nn::Initializer;
use burn::nn::attention::{MhaInput, MultiHeadAttention, MultiHeadAttentionConfig};
use burn::tensor::{Bool, Device, Tensor};

use crate::zero::zero_linear;

/// Configuration of the foresight queries.
#[derive(Config, Debug)]
pub struct ForesightQueriesConfig {
    /// Model width `d`.
    pub d_model: usize,
    /// `N_p` (paper: 17).
    #[config(default = 17)]
    pub n_proximal: usize,
    /// `N_c` (paper: 17).
    #[config(default = 17)]
    pub n_route: usize,
    /// Heads of the priming attentions.
    #[config(default = 4)]
    pub n_heads: usize,
    /// Whether the queries attend to the memories (Table 3, "+ query priming").
    #[config(default = true)]
    pub priming: bool,
}

/// `Q^p`, `Q^c` and their priming attentions.
#[derive(Module, Debug)]
pub struct ForesightQueries {
    /// `[N_p, d]`.
    pub proximal: Param<Tensor<2>>,
    /// `[N_c, d]`.
    pub route: Param<Tensor<2>>,
    attn_p: Option<MultiHeadAttention>,
    attn_c: Option<MultiHeadAttention>,
}

impl ForesightQueriesConfig {
    /// Builds the queries (normal init, std 0.02).
    pub fn init(&self, device: &Device) -> ForesightQueries {
        let init = Initializer::Normal {
            mean: 0.0,
            std: 0.02,
        };
        let mha = || {
            MultiHeadAttentionConfig::new(self.d_model, self.n_heads)
                .with_dropout(0.0)
                .init(device)
        };
        ForesightQueries {
            proximal: init.init([self.n_proximal, self.d_model], device),
            route: init.init([self.n_route, self.d_model], device),
            attn_p: self.priming.then(mha),
            attn_c: self.priming.then(mha),
        }
    }
}

fn prime(
    q: Tensor<3>,
    attn: Option<&MultiHeadAttention>,
    memory: Tensor<3>,
    pad: Tensor<2, Bool>,
) -> Tensor<3> {
    match attn {
        Some(a) => {
            q.clone()
                + a.forward(MhaInput::new(q, memory.clone(), memory).mask_pad(pad))
                    .context
        }
        None => q,
    }
}

impl ForesightQueries {
    /// The priming attentions' output projections set to zero (new ones
    /// built on `device`), so `Q̃ = Q` until they train, as a zero-initialised
    /// residual branch starts; the paper does not say how they start. Without
    /// priming, unchanged.
    pub fn with_priming_closed(mut self, device: &Device) -> Self {
        let d = self.proximal.val().dims()[1];
        for attn in [self.attn_p.as_mut(), self.attn_c.as_mut()]
            .into_iter()
            .flatten()
        {
            attn.output = zero_linear(d, d, device);
        }
        self
    }

    /// The primed queries `(Q̃^p, Q̃^c)`.
    ///
    /// # Shapes
    /// - recent: `[B, R * 17, d]`, recent_pad: `[B, R * 17]`
    /// - route: `[B, A, d]`, route_pad: `[B, A]`
    /// - output: `[B, N_p, d]`, `[B, N_c, d]`
    pub fn forward(
        &self,
        recent: Tensor<3>,
        recent_pad: Tensor<2, Bool>,
        route: Tensor<3>,
        route_pad: Tensor<2, Bool>,
    ) -> (Tensor<3>, Tensor<3>) {
        let b = recent.dims()[0];
        let qp = self.proximal.val().unsqueeze::<3>().repeat_dim(0, b);
        let qc = self.route.val().unsqueeze::<3>().repeat_dim(0, b);
        (
            prime(qp, self.attn_p.as_ref(), recent, recent_pad),
            prime(qc, self.attn_c.as_ref(), route, route_pad),
        )
    }
}
