//! The Llama decoder `f_theta` (Sec. 3.4): token embedding, `n_layers`
//! blocks of pre-norm grouped-query self-attention and SwiGLU, a final
//! RMSNorm and the output projection. Field names follow the Hugging Face
//! checkpoint keys (`model.layers.N.self_attn.q_proj.weight`, ...), so the
//! loader in `hf.rs` is one table.

use burn::module::Module;
use burn::nn::{Embedding, EmbeddingConfig, Linear, LinearConfig, RmsNorm, RmsNormConfig};
use burn::tensor::{Bool, Device, Int, Tensor, TensorData};

use crate::cpu_kernels::silu;
use crate::error::{ModelError, Result};
use crate::llama_config::LlamaConfig;
use crate::rope::{Rope, Rotation};
use crate::softmax::masked_softmax;

/// Grouped-query self-attention.
#[derive(Module, Debug)]
pub struct SelfAttention {
    /// `[d, H * hd]`.
    pub q_proj: Linear,
    /// `[d, KV * hd]`.
    pub k_proj: Linear,
    /// `[d, KV * hd]`.
    pub v_proj: Linear,
    /// `[H * hd, d]`.
    pub o_proj: Linear,
    n_heads: usize,
    n_kv_heads: usize,
    head_dim: usize,
}

/// A linear layer; on a recorded graph over the rows of `x`: `[B, L, d]`
/// folded to `[B L, d]` (a view), so that the product, and its gradient for
/// `x`, is one matrix multiplication of `B L` rows, which burn-flex splits
/// across its threads, instead of `B` products of `L` rows each (burn 0.22's
/// transform policy keeps them batched when `L` is not a multiple of 32), each
/// packing the weight again (a training step of the small preset 1.09x in an
/// interleaved comparison). Off the graph the batched form stays: folding
/// measured no faster there, and inference keeps the products, and so the
/// rounding, of its batched form.
///
/// # Shapes
/// - x: `[B, L, d_in]` -> `[B, L, d_out]`
fn rows(linear: &Linear, x: Tensor<3>) -> Tensor<3> {
    if !x.is_tracked() {
        return linear.forward(x);
    }
    let [b, l, d] = x.dims();
    let y = linear.forward(x.reshape([b * l, d]));
    let out = y.dims()[1];
    y.reshape([b, l, out])
}

impl SelfAttention {
    /// The rotation is gathered once per forward pass ([`Rope::rotation`]).
    /// Each key/value head serves `n_heads / n_kv_heads` query heads, which
    /// attend as rows of one product against that head's keys (no copy of
    /// the keys and values per query head).
    ///
    /// # Shapes
    /// - x: `[B, L, d]`; mask: `[B, 1, L, L]` (`true` = masked) -> `[B, L, d]`
    pub fn forward(&self, x: Tensor<3>, rotation: &Rotation, mask: Tensor<4, Bool>) -> Tensor<3> {
        let [b, l, _] = x.dims();
        let (h, kv, hd) = (self.n_heads, self.n_kv_heads, self.head_dim);
        let g = h / kv;
        let split = |t: Tensor<3>, heads: usize| t.reshape([b, l, heads, hd]).swap_dims(1, 2);
        // The scores' 1 / sqrt(hd) is folded into the queries' rotation.
        let q = rotation
            .scaled(1.0 / (hd as f64).sqrt())
            .rotate(split(rows(&self.q_proj, x.clone()), h));
        let k = rotation.rotate(split(rows(&self.k_proj, x.clone()), kv));
        let v = split(rows(&self.v_proj, x), kv);
        // Query head `j * g + i` uses key/value head `j`: `[B, KV, g * L, hd]`.
        let q = q.reshape([b, kv, g * l, hd]);
        let mask = if g == 1 { mask } else { mask.repeat_dim(2, g) };
        let attn = masked_softmax(q.matmul(k.transpose()), mask);
        let out = attn
            .matmul(v)
            .reshape([b, h, l, hd])
            .swap_dims(1, 2)
            .reshape([b, l, h * hd]);
        rows(&self.o_proj, out)
    }
}

/// SwiGLU feed-forward: `down(silu(gate(x)) * up(x))`.
#[derive(Module, Debug)]
pub struct Mlp {
    /// `[d, d_ff]`.
    pub gate_proj: Linear,
    /// `[d, d_ff]`.
    pub up_proj: Linear,
    /// `[d_ff, d]`.
    pub down_proj: Linear,
}

impl Mlp {
    /// # Shapes
    /// - x: `[B, L, d]` -> `[B, L, d]`
    pub fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        let gate = silu(rows(&self.gate_proj, x.clone()));
        rows(&self.down_proj, gate * rows(&self.up_proj, x))
    }
}

/// One pre-norm decoder block.
#[derive(Module, Debug)]
pub struct DecoderLayer {
    /// Attention.
    pub self_attn: SelfAttention,
    /// Feed-forward.
    pub mlp: Mlp,
    /// Norm before attention.
    pub input_layernorm: RmsNorm,
    /// Norm before the feed-forward.
    pub post_attention_layernorm: RmsNorm,
}

impl DecoderLayer {
    /// # Shapes
    /// - x: `[B, L, d]` -> `[B, L, d]`
    pub fn forward(&self, x: Tensor<3>, rotation: &Rotation, mask: Tensor<4, Bool>) -> Tensor<3> {
        let h = x.clone()
            + self
                .self_attn
                .forward(self.input_layernorm.forward(x), rotation, mask);
        h.clone() + self.mlp.forward(self.post_attention_layernorm.forward(h))
    }
}

/// The Llama model.
#[derive(Module, Debug)]
pub struct Llama {
    /// `[vocab, d]`.
    pub embed_tokens: Embedding,
    /// The blocks.
    pub layers: Vec<DecoderLayer>,
    /// Final norm.
    pub norm: RmsNorm,
    /// `[d, vocab]`; `None` when tied to the embedding.
    pub lm_head: Option<Linear>,
    rope: Rope,
    vocab_size: usize,
    max_seq_len: usize,
}

impl LlamaConfig {
    /// A randomly initialised model (checks the config, and that its
    /// weights fit in this process's memory, first).
    pub fn init(&self, device: &Device) -> Result<Llama> {
        self.check()?;
        crate::budget::check_fits("Llama config", self.parameter_bytes())?;
        let lin = |i, o| LinearConfig::new(i, o).with_bias(false).init(device);
        let norm = || {
            RmsNormConfig::new(self.d_model)
                .with_epsilon(self.rms_norm_eps)
                .init(device)
        };
        let (h, kv, hd) = (self.n_heads, self.n_kv_heads, self.head_dim);
        let layers = (0..self.n_layers)
            .map(|_| DecoderLayer {
                self_attn: SelfAttention {
                    q_proj: lin(self.d_model, h * hd),
                    k_proj: lin(self.d_model, kv * hd),
                    v_proj: lin(self.d_model, kv * hd),
                    o_proj: lin(h * hd, self.d_model),
                    n_heads: h,
                    n_kv_heads: kv,
                    head_dim: hd,
                },
                mlp: Mlp {
                    gate_proj: lin(self.d_model, self.d_ff),
                    up_proj: lin(self.d_model, self.d_ff),
                    down_proj: lin(self.d_ff, self.d_model),
                },
                input_layernorm: norm(),
                post_attention_layernorm: norm(),
            })
            .collect();
        Ok(Llama {
            embed_tokens: EmbeddingConfig::new(self.vocab_size, self.d_model).init(device),
            layers,
            norm: norm(),
            lm_head: (!self.tie_word_embeddings).then(|| lin(self.d_model, self.vocab_size)),
            rope: Rope::new(self.max_seq_len, hd, self.rope_theta, device),
            vocab_size: self.vocab_size,
            max_seq_len: self.max_seq_len,
        })
    }
}

/// Position of each token: the number of unpadded tokens before it.
/// Computed on the device (a cumulative sum), with no host round trip.
fn padded_positions(padding: Tensor<2, Bool>) -> Tensor<2, Int> {
    let kept = padding.bool_not().int();
    kept.clone().cumsum(1) - kept
}

impl Llama {
    /// Vocabulary size.
    pub fn vocab_size(&self) -> usize {
        self.vocab_size
    }

    /// Longest sequence.
    pub fn max_seq_len(&self) -> usize {
        self.max_seq_len
    }

    /// Token embeddings.
    ///
    /// # Shapes
    /// - tokens: `[B, L]` -> `[B, L, d]`
    pub fn embed(&self, tokens: Tensor<2, Int>) -> Tensor<3> {
        self.embed_tokens.forward(tokens)
    }

    /// The decoder over embeddings, causal, with optional key padding
    /// (`true` = padded, never attended to; positions skip padded tokens, so
    /// padding anywhere in the sequence leaves the other outputs unchanged).
    /// Returns the final-norm hidden states.
    ///
    /// # Shapes
    /// - x: `[B, L, d]`; padding: `[B, L]` -> `[B, L, d]`
    pub fn forward_embeddings(&self, x: Tensor<3>, padding: Option<Tensor<2, Bool>>) -> Tensor<3> {
        let [b, l, _] = x.dims();
        let device = x.device();
        let mut mask = Tensor::<2, Bool>::tril_mask([l, l], 0, &device)
            .unsqueeze::<4>()
            .repeat_dim(0, b);
        let positions = padding.as_ref().map(|p| padded_positions(p.clone()));
        if let Some(p) = padding {
            // Padded keys are masked for every query; each position still sees
            // itself, so a padded query's softmax row stays defined.
            let keys = p
                .unsqueeze_dim::<3>(1)
                .unsqueeze_dim::<4>(1)
                .repeat_dim(2, l);
            let off_diagonal: Vec<bool> = (0..l * l).map(|k| k / l != k % l).collect();
            let off_diagonal = crate::mask::mask(&off_diagonal, [l, l], &device);
            mask = mask.bool_or(keys.bool_and(off_diagonal.unsqueeze::<4>().repeat_dim(0, b)));
        }
        let rotation = self.rope.rotation(b, l, positions.as_ref());
        let mut h = x;
        for layer in &self.layers {
            h = layer.forward(h, &rotation, mask.clone());
        }
        self.norm.forward(h)
    }

    /// Vocabulary logits of hidden states.
    ///
    /// # Shapes
    /// - hidden: `[B, L, d]` -> `[B, L, vocab]`
    pub fn logits(&self, hidden: Tensor<3>) -> Tensor<3> {
        match &self.lm_head {
            Some(head) => head.forward(hidden),
            None => hidden.matmul(self.embed_tokens.weight.val().transpose().unsqueeze::<3>()),
        }
    }

    /// Logits of a token sequence, validated (ids in range, length within
    /// `max_seq_len`).
    ///
    /// # Shapes
    /// - tokens: `L` ids -> `[L, vocab]` as rows of `f32`
    pub fn token_logits(&self, tokens: &[i64], device: &Device) -> Result<Vec<Vec<f32>>> {
        for (index, &id) in tokens.iter().enumerate() {
            if id < 0 || id as usize >= self.vocab_size {
                return Err(ModelError::TokenOutOfRange {
                    index,
                    id,
                    vocab: self.vocab_size,
                });
            }
        }
        if tokens.len() > self.max_seq_len {
            return Err(ModelError::SequenceTooLong {
                len: tokens.len(),
                max: self.max_seq_len,
            });
        }
        if tokens.is_empty() {
            return Ok(Vec::new());
        }
        let t = Tensor::<2, Int>::from_data(
            TensorData::new(tokens.to_vec(), [1, tokens.len()]),
            device,
        );
        let logits = self.logits(self.forward_embeddings(self.embed(t), None));
        let flat: Vec<f32> = logits
            .into_data()
            .convert::<f32>()
            .try_to_vec()
            .map_err(|e| ModelError::Device {
                name: "tensor".into(),
                reason: format!("{e:?}"),
            })?;
        Ok(flat.chunks(self.vocab_size).map(<[f32]>::to_vec).collect())
    }
}
