//! Llama hyper-parameters, and the Hugging Face `config.json` they come
//! from (both the older Llama-2 form and transformers 5's).

use std::path::Path;

use burn::config::Config;
use serde_json::Value;

use crate::error::ModelError;

type Res<T> = std::result::Result<T, ModelError>;

/// Llama architecture (RMSNorm, RoPE, SwiGLU, grouped-query attention).
#[derive(Config, Debug, PartialEq)]
pub struct LlamaConfig {
    /// Vocabulary size.
    pub vocab_size: usize,
    /// Model width `d`.
    pub d_model: usize,
    /// Decoder layers.
    pub n_layers: usize,
    /// Query heads.
    pub n_heads: usize,
    /// Key/value heads (grouped-query attention; `n_heads` for plain MHA).
    pub n_kv_heads: usize,
    /// SwiGLU hidden width.
    pub d_ff: usize,
    /// Width of one head (`d_model / n_heads` in most checkpoints).
    pub head_dim: usize,
    /// RMSNorm epsilon.
    #[config(default = 1e-5)]
    pub rms_norm_eps: f64,
    /// RoPE base.
    #[config(default = 10000.0)]
    pub rope_theta: f64,
    /// Longest sequence.
    #[config(default = 2048)]
    pub max_seq_len: usize,
    /// Whether the output projection reuses the token embedding.
    #[config(default = false)]
    pub tie_word_embeddings: bool,
}

impl LlamaConfig {
    /// LLaMA-2-7B / Vicuna-7B dimensions (the paper's LLM).
    pub fn llama2_7b() -> Self {
        Self::new(32000, 4096, 32, 32, 32, 11008, 128).with_max_seq_len(4096)
    }

    /// Checks the relations between fields.
    pub fn check(&self) -> Res<()> {
        let bad = |field: &str, reason: String| ModelError::InvalidConfig {
            field: field.into(),
            reason,
        };
        for (field, v) in [
            ("vocab_size", self.vocab_size),
            ("d_model", self.d_model),
            ("n_layers", self.n_layers),
            ("n_heads", self.n_heads),
            ("n_kv_heads", self.n_kv_heads),
            ("d_ff", self.d_ff),
            ("head_dim", self.head_dim),
            ("max_seq_len", self.max_seq_len),
        ] {
            if v == 0 {
                return Err(bad(field, "must be > 0".into()));
            }
            crate::budget::check_dimension(field, v)?;
        }
        if !self.n_heads.is_multiple_of(self.n_kv_heads) {
            return Err(bad(
                "n_kv_heads",
                format!(
                    "{} does not divide n_heads = {}",
                    self.n_kv_heads, self.n_heads
                ),
            ));
        }
        if !self.head_dim.is_multiple_of(2) {
            return Err(bad(
                "head_dim",
                format!("{} is odd; RoPE needs pairs", self.head_dim),
            ));
        }
        if !(self.rms_norm_eps > 0.0 && self.rope_theta > 0.0) {
            return Err(bad("rms_norm_eps/rope_theta", "must be > 0".into()));
        }
        Ok(())
    }

    /// Bytes of the f32 weights and RoPE tables this configuration
    /// allocates (saturating: never overflows, whatever the fields).
    pub fn parameter_bytes(&self) -> u128 {
        let u = |x: usize| x as u128;
        let (d, v, ff) = (u(self.d_model), u(self.vocab_size), u(self.d_ff));
        let q = u(self.n_heads).saturating_mul(u(self.head_dim));
        let kv = u(self.n_kv_heads).saturating_mul(u(self.head_dim));
        let per_layer = d
            .saturating_mul(q.saturating_mul(2).saturating_add(kv.saturating_mul(2)))
            .saturating_add(d.saturating_mul(ff).saturating_mul(3))
            .saturating_add(d.saturating_mul(2));
        let embeddings = v
            .saturating_mul(d)
            .saturating_mul(if self.tie_word_embeddings { 1 } else { 2 });
        let rope = u(self.max_seq_len)
            .saturating_mul(u(self.head_dim))
            .saturating_mul(2);
        crate::budget::f32_bytes(
            per_layer
                .saturating_mul(u(self.n_layers))
                .saturating_add(embeddings)
                .saturating_add(rope)
                .saturating_add(d),
        )
    }

    /// Parses a Hugging Face `config.json`: `hidden_size`, `intermediate_size`,
    /// `num_hidden_layers`, `num_attention_heads`, `num_key_value_heads`
    /// (default: MHA), `head_dim` (default `hidden_size / heads`), `rms_norm_eps`,
    /// `rope_theta` at the top level or in `rope_parameters` (default 10000),
    /// `max_position_embeddings`, `tie_word_embeddings`. Rope scaling other than
    /// the default is refused rather than silently ignored.
    pub fn from_hf_json(path: &Path) -> Res<Self> {
        let text = forefly_metrics::read_regular_text(path).map_err(|source| ModelError::Io {
            path: path.into(),
            source,
        })?;
        let v: Value = forefly_metrics::parse_json_strict(&text).map_err(|e| ModelError::Json {
            path: path.into(),
            message: e.to_string(),
        })?;
        let field = |name: &str, reason: &str| ModelError::ConfigField {
            path: path.into(),
            field: name.into(),
            reason: reason.into(),
        };
        let uint = |name: &str| -> Res<usize> {
            v.get(name)
                .and_then(Value::as_u64)
                .map(|x| x as usize)
                .ok_or_else(|| field(name, "missing or not a non-negative integer"))
        };
        let opt_uint = |name: &str| {
            v.get(name)
                .filter(|x| !x.is_null())
                .map(|_| uint(name))
                .transpose()
        };
        let d_model = uint("hidden_size")?;
        let n_heads = uint("num_attention_heads")?;
        let n_kv_heads = opt_uint("num_key_value_heads")?.unwrap_or(n_heads);
        let head_dim = opt_uint("head_dim")?.unwrap_or(d_model.checked_div(n_heads).unwrap_or(0));
        let rope = v.get("rope_parameters").filter(|x| x.is_object());
        let rope_theta = match (v.get("rope_theta"), rope.and_then(|r| r.get("rope_theta"))) {
            (Some(x), _) | (None, Some(x)) => x
                .as_f64()
                .ok_or_else(|| field("rope_theta", "not a number"))?,
            (None, None) => 10000.0,
        };
        let scaling = v.get("rope_scaling").filter(|x| !x.is_null()).or(rope);
        if let Some(kind) = scaling
            .and_then(|s| s.get("rope_type").or_else(|| s.get("type")))
            .and_then(Value::as_str)
            && kind != "default"
        {
            return Err(field(
                "rope_scaling",
                "only the default RoPE is implemented",
            ));
        }
        let cfg = Self {
            vocab_size: uint("vocab_size")?,
            d_model,
            n_layers: uint("num_hidden_layers")?,
            n_heads,
            n_kv_heads,
            d_ff: uint("intermediate_size")?,
            head_dim,
            rms_norm_eps: match v.get("rms_norm_eps").filter(|x| !x.is_null()) {
                Some(x) => x
                    .as_f64()
                    .ok_or_else(|| field("rms_norm_eps", "not a number"))?,
                None => 1e-6,
            },
            rope_theta,
            max_seq_len: opt_uint("max_position_embeddings")?.unwrap_or(2048),
            // `"yes"` is not `true`: a value of another type is an error,
            // not the default.
            tie_word_embeddings: match v.get("tie_word_embeddings").filter(|x| !x.is_null()) {
                Some(x) => x
                    .as_bool()
                    .ok_or_else(|| field("tie_word_embeddings", "not true or false"))?,
                None => false,
            },
        };
        cfg.check().map_err(|e| match e {
            // Named as the file names it.
            ModelError::InvalidConfig { field, reason } => ModelError::ConfigField {
                path: path.into(),
                field: hf_name(&field).into(),
                reason,
            },
            other => other,
        })?;
        Ok(cfg)
    }
}

/// The Hugging Face `config.json` key of a [`LlamaConfig`] field.
fn hf_name(field: &str) -> &str {
    match field {
        "d_model" => "hidden_size",
        "n_layers" => "num_hidden_layers",
        "n_heads" => "num_attention_heads",
        "n_kv_heads" => "num_key_value_heads",
        "d_ff" => "intermediate_size",
        "max_seq_len" => "max_position_embeddings",
        other => other,
    }
}
