//! LoRA on the LLM (Sec. 4.1: the LLM is fine-tuned with LoRA, the base
//! frozen), with burn's own `apply_lora`: every base parameter is frozen and
//! the attention projections (optionally the MLP's too) get trainable
//! low-rank factors `A [d_in, r]`, `B [r, d_out]` with `B = 0` at start, so the
//! adapted model starts exactly as the base one.

use burn::config::Config;
use burn::module::{Lora, Module, ModuleVisitor, Param, ParamGroup};
use burn::tensor::Tensor;

use crate::error::ModelError;
use crate::llama::Llama;

/// Where and how large the adapters are.
#[derive(Config, Debug, PartialEq)]
pub struct LoraConfig {
    /// Rank `r`.
    #[config(default = 8)]
    pub rank: usize,
    /// Scale numerator: the update is `alpha / r * A B`.
    #[config(default = 16.0)]
    pub alpha: f64,
    /// Also adapt `gate_proj`, `up_proj`, `down_proj`.
    #[config(default = false)]
    pub mlp: bool,
}

/// Trainable and total parameter counts (elements).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ParamCounts {
    /// Parameters that receive gradients.
    pub trainable: usize,
    /// All parameters, LoRA factors included.
    pub total: usize,
}

/// Counts the parameters of any module. Trainability is read from the
/// tensors, which track it on an autodiff device (`device.autodiff()`, as in
/// training); on a plain device every parameter counts as frozen.
pub fn param_counts<M: Module>(module: &M) -> ParamCounts {
    struct Count(ParamCounts);
    impl ModuleVisitor for Count {
        fn visit_float<const D: usize>(&mut self, p: &Param<Tensor<D>>) {
            let n = p.val().shape().num_elements();
            self.0.total += n;
            if p.is_require_grad() {
                self.0.trainable += n;
            }
        }
    }
    let mut c = Count(ParamCounts {
        trainable: 0,
        total: 0,
    });
    module.visit(&mut c);
    c.0
}

impl Llama {
    /// The model with LoRA adapters on the attention projections (and the MLP
    /// ones when `config.mlp`); everything else frozen.
    pub fn with_lora(self, config: &LoraConfig) -> crate::Result<Self> {
        if config.rank == 0 {
            return Err(ModelError::InvalidConfig {
                field: "lora.rank".into(),
                reason: "must be > 0".into(),
            });
        }
        let pattern = if config.mlp {
            r"(self_attn\.(q|k|v|o)_proj|mlp\.(gate|up|down)_proj)\.weight$"
        } else {
            r"self_attn\.(q|k|v|o)_proj\.weight$"
        };
        let group = ParamGroup::from_regex(pattern).map_err(|e| ModelError::InvalidConfig {
            field: "lora.pattern".into(),
            reason: format!("{e:?}"),
        })?;
        Ok(self.apply_lora(Lora::new(config.rank, config.alpha).set_param_group(group)))
    }
}
