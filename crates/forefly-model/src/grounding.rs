//! The target grounding head: is the object the instruction names below the
//! UAV? A learned detector inside the network, read by the action head
//! (issue 17; the paper leaves where to stop to the LLM, and TravelUAV's
//! realistic assistant level runs an open-vocabulary detector given the
//! object's description for its "landing" notice).
//!
//! ```text
//! α = softmax_i(h_i · q / √d)               over the instruction's states (pads excluded)
//! t = Σ_i α_i h_i                            the phrase the instruction names, as read
//! π^cls = softmax(W_cls t),  π^col = softmax(W_col t)   its class and colour
//! s_p = Σ_{c,k} π^cls_c π^col_k z_{p,(c,k)}  each of the down view's 17 tokens
//! logit = a · logsumexp_p s_p + b            "the named object is in the down view"
//! ```
//! With the config's class and colour words, `π^cls` and `π^col` are read
//! by [`WordPointer`]s instead (the word after the context that names the
//! target, answered by the word itself: an open vocabulary).
//! `z` is the frozen encoder's presence head ([`crate::VisualEncoder::pair_logits`]:
//! which (class, colour) pairs a token's cell holds, pretrained on the
//! world's free labels), so the head learns to read the words, not to see
//! anew. The class and colour are read apart, so a colour learnt on cars
//! serves a statue. The LLM is causal and the instruction comes first, so
//! `h_i` depends on the words alone. The logit is fitted to the
//! target-below label and `π` to the target's class and colour (training
//! signals only); the action head reads `σ(logit)` through a learned
//! embedding, without gradient.

use burn::config::Config;
use burn::module::{Module, Param};
use burn::nn::{Initializer, Linear, LinearConfig};
use burn::tensor::activation::{sigmoid, softmax};
use burn::tensor::{Bool, Device, Int, Tensor};

use crate::word_pointer::{WordPointer, WordPointerConfig};

/// Index of the down camera among the five views (front, rear, left,
/// right, down).
pub const DOWN_VIEW: usize = 4;

/// Configuration of [`TargetGrounding`].
#[derive(Config, Debug)]
pub struct TargetGroundingConfig {
    /// Model width `d`.
    pub d_model: usize,
    /// Classes of the presence head's pairs.
    pub classes: usize,
    /// Colours of the presence head's pairs (pair `(c, k)` is label
    /// `c * colours + k`).
    pub colours: usize,
    /// The token id of each class's word: when given (`classes` of them),
    /// the class is read by a [`WordPointer`] in place of `W_cls` (an open
    /// vocabulary: a class never a target in training is read too). Empty:
    /// `W_cls`, as before.
    #[config(default = "Vec::new()")]
    pub class_words: Vec<u32>,
    /// The same for the colours (`colours` of them) and `W_col`.
    #[config(default = "Vec::new()")]
    pub colour_words: Vec<u32>,
    /// Whether the action queries also read *where* the named object is:
    /// each down-view token's own calibrated score `σ(a s_p + b)` through a
    /// learned embedding ([`TargetGrounding::where_found`], starting at
    /// zero), beside the whole view's `σ(logit)`. `false`: the view's
    /// score alone, as before.
    #[config(default = false)]
    pub cell_map: bool,
    /// Down-view tokens the cell map reads (the encoder's 17: the global
    /// token and the 4x4 cells).
    #[config(default = 17)]
    pub tokens: usize,
}

impl TargetGroundingConfig {
    /// Builds the head on `device`; the embedding the action queries read
    /// starts at zero, so a new head changes no action until it trains.
    pub fn init(&self, device: &Device) -> TargetGrounding {
        let d = self.d_model;
        let init = Initializer::Normal {
            mean: 0.0,
            std: 0.02,
        };
        TargetGrounding {
            query: init.init([d], device),
            class: LinearConfig::new(d, self.classes).init(device),
            colour: LinearConfig::new(d, self.colours).init(device),
            scale: Initializer::Ones.init([1], device),
            bias: Initializer::Zeros.init([1], device),
            found: crate::zero::zero_linear(1, d, device),
            where_found: self
                .cell_map
                .then(|| crate::zero::zero_linear(self.tokens, d, device)),
            class_words: (!self.class_words.is_empty())
                .then(|| WordPointerConfig::new(d, self.class_words.clone()).init(device)),
            colour_words: (!self.colour_words.is_empty())
                .then(|| WordPointerConfig::new(d, self.colour_words.clone()).init(device)),
        }
    }
}

/// The grounding head (see the module documentation).
#[derive(Module, Debug)]
pub struct TargetGrounding {
    /// `q`, `[d]`: which instruction states name the target.
    pub query: Param<Tensor<1>>,
    /// `W_cls` (unused beside [`TargetGrounding::class_words`], kept so
    /// that checkpoints of either kind load).
    pub class: Linear,
    /// `W_col` (the same beside [`TargetGrounding::colour_words`]).
    pub colour: Linear,
    /// `a`, `[1]`.
    pub scale: Param<Tensor<1>>,
    /// `b`, `[1]`.
    pub bias: Param<Tensor<1>>,
    /// Embeds `σ(logit)` for the action queries' states.
    pub found: Linear,
    /// Embeds the down-view tokens' own scores `σ(a s_p + b)` (`[17] -> d`)
    /// for the action queries' states, when the config asks for the cell
    /// map.
    pub where_found: Option<Linear>,
    /// The class's word pointer, when the config names the class words.
    pub class_words: Option<WordPointer>,
    /// The colour's word pointer, when the config names the colour words.
    pub colour_words: Option<WordPointer>,
}

/// What the head says of a batch.
#[derive(Debug, Clone)]
pub struct Grounding {
    /// The logit that the named object is in the down view, `[B]`.
    pub logit: Tensor<1>,
    /// Each down-view token's own logit that it holds the named object,
    /// `a s_p + b`, `[B, 17]` (the global token, then the 4x4 cells).
    pub cells: Tensor<2>,
    /// The class it reads in the instruction, logits `[B, classes]`.
    pub class_logits: Tensor<2>,
    /// The colour it reads, logits `[B, colours]`.
    pub colour_logits: Tensor<2>,
}

impl TargetGrounding {
    /// Reads the instruction and looks for its object in the down view.
    ///
    /// # Shapes
    /// - instruction: the LLM's states at the instruction, `[B, L_i, d]`;
    ///   its token ids `[B, L_i]`; pad `[B, L_i]` (`true` = padded)
    /// - pairs: the presence logits of the down view's tokens,
    ///   `[B, 17, classes * colours]`
    pub fn forward(
        &self,
        instruction: Tensor<3>,
        ids: Tensor<2, Int>,
        pad: Tensor<2, Bool>,
        pairs: Tensor<3>,
    ) -> Grounding {
        let [b, l, d] = instruction.dims();
        let q = self.query.val().reshape([1, d, 1]).repeat_dim(0, b);
        let scores = instruction.clone().matmul(q).reshape([b, l]) / (d as f64).sqrt();
        // A fully padded row weighs its positions equally (no NaN).
        let alpha = softmax(scores.mask_fill(pad.clone(), -1e9), 1);
        let phrase = alpha
            .unsqueeze_dim::<3>(1)
            .matmul(instruction.clone())
            .reshape([b, d]);
        let read = |pointer: &Option<WordPointer>, linear: &Linear| match pointer {
            Some(p) => p.forward(instruction.clone(), ids.clone(), pad.clone()),
            None => linear.forward(phrase.clone()),
        };
        let class_logits = read(&self.class_words, &self.class);
        let colour_logits = read(&self.colour_words, &self.colour);
        let (c, k) = (class_logits.dims()[1], colour_logits.dims()[1]);
        let pi = softmax(class_logits.clone(), 1).reshape([b, c, 1])
            * softmax(colour_logits.clone(), 1).reshape([b, 1, k]);
        let n = pairs.dims()[1];
        let s = pairs.matmul(pi.reshape([b, c * k, 1])).reshape([b, n]);
        let m = s.clone().max_dim(1).detach();
        let cells = s.clone() * self.scale.val().reshape([1, 1]) + self.bias.val().reshape([1, 1]);
        let lse = (m.clone() + (s - m).exp().sum_dim(1).log()).reshape([b]);
        Grounding {
            logit: lse * self.scale.val() + self.bias.val(),
            cells,
            class_logits,
            colour_logits,
        }
    }

    /// What the action queries' states gain from what the head found: its
    /// `σ(logit)` and, with the cell map, its tokens' `σ(cells)` (no
    /// gradient flows back into the head or the detector).
    ///
    /// # Shapes
    /// - `found.logit` `[B]`, `found.cells` `[B, 17]` -> `[B, 1, d]`
    pub fn embed(&self, found: &Grounding) -> Tensor<3> {
        let [b] = found.logit.dims();
        let mut e = self
            .found
            .forward(sigmoid(found.logit.clone().detach()).reshape([b, 1]));
        if let Some(w) = &self.where_found {
            e = e + w.forward(sigmoid(found.cells.clone().detach()));
        }
        e.unsqueeze_dim::<3>(1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::TensorData;

    fn t3(v: Vec<f32>, dims: [usize; 3], device: &Device) -> Tensor<3> {
        Tensor::<3>::from_data(TensorData::new(v, dims), device)
    }

    #[test]
    fn the_named_pair_decides_and_padding_does_not() {
        let device = Device::flex();
        device.seed(3);
        let mut g = TargetGroundingConfig::new(4, 2, 3).init(&device);
        let (b, d) = (2, 4);
        // One instruction state; W_cls and W_col read its first two entries:
        // sample 0 names pair (1, 2), sample 1 pair (0, 0), sharply.
        let mut w_cls = vec![0f32; d * 2];
        w_cls[1] = 40.0; // state[0] -> class 1
        w_cls[2 + 1] = -40.0;
        let mut w_col = vec![0f32; d * 3];
        w_col[2] = 40.0; // state[0] -> colour 2
        w_col[3 + 2] = -40.0;
        g.class.weight = Param::from_tensor(Tensor::<2>::from_data(
            TensorData::new(w_cls, [d, 2]),
            &device,
        ));
        g.colour.weight = Param::from_tensor(Tensor::<2>::from_data(
            TensorData::new(w_col, [d, 3]),
            &device,
        ));
        g.class.bias = None;
        g.colour.bias = None;
        let instr = vec![
            1.0, 0.0, 0.0, 0.0, 5.0, 5.0, 5.0, 5.0, // sample 0, pad second
            -1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, // sample 1
        ];
        let pad = crate::mask(&[false, true, false, false], [b, 2], &device);
        // Two tokens of 6 pair logits; token 1 of both holds pair (1, 2) = 5.
        let mut pairs = vec![-6f32; b * 2 * 6];
        pairs[6 + 5] = 6.0;
        pairs[12 + 6 + 5] = 6.0;
        let ids =
            Tensor::<2, Int>::from_data(TensorData::new(vec![1i64, 2, 3, 4], [b, 2]), &device);
        let out = g.forward(
            t3(instr, [b, 2, d], &device),
            ids,
            pad,
            t3(pairs, [b, 2, 6], &device),
        );
        let logit = out
            .logit
            .clone()
            .into_data()
            .try_to_vec::<f32>()
            .expect("f32");
        // Sample 0 looks for (1, 2) and finds it: about logsumexp(-6, 6) = 6;
        // sample 1 looks for (0, 0), absent everywhere: about -6 + ln 2.
        assert!((logit[0] - 6.0).abs() < 1e-3, "{logit:?}");
        assert!((logit[1] - (-6.0 + 2f32.ln())).abs() < 1e-3, "{logit:?}");
        assert_eq!(out.class_logits.dims(), [b, 2]);
        assert_eq!(out.colour_logits.dims(), [b, 3]);
        // Each token's own logit: token 1 holds the pair (about a 6 + b).
        let cells = out
            .cells
            .clone()
            .into_data()
            .try_to_vec::<f32>()
            .expect("f32");
        assert_eq!(out.cells.dims(), [b, 2]);
        assert!(
            (cells[1] - 6.0).abs() < 1e-3 && (cells[0] + 6.0).abs() < 1e-3,
            "{cells:?}"
        );
        // A new head adds exactly nothing to the action queries.
        let e = g.embed(&out);
        assert_eq!(e.dims(), [b, 1, d]);
        assert_eq!(
            e.into_data().try_to_vec::<f32>().expect("f32"),
            vec![0.0; b * d]
        );
    }

    #[test]
    fn with_the_cell_map_the_action_reads_where_the_object_is() {
        let device = Device::flex();
        let (b, d) = (1, 3);
        let mut g = TargetGroundingConfig::new(d, 1, 1)
            .with_cell_map(true)
            .with_tokens(2)
            .init(&device);
        let found = |cells: Vec<f32>| Grounding {
            logit: Tensor::<1>::from_data(TensorData::new(vec![2.0f32], [b]), &device),
            cells: Tensor::<2>::from_data(TensorData::new(cells, [b, 2]), &device),
            class_logits: Tensor::<2>::zeros([b, 1], &device),
            colour_logits: Tensor::<2>::zeros([b, 1], &device),
        };
        let (left, right) = (found(vec![9.0, -9.0]), found(vec![-9.0, 9.0]));
        let e = |g: &TargetGrounding, f: &Grounding| {
            g.embed(f).into_data().try_to_vec::<f32>().expect("f32")
        };
        // Closed at the start: nothing, wherever the object is.
        assert_eq!(e(&g, &left), vec![0.0; d]);
        assert_eq!(e(&g, &right), vec![0.0; d]);
        // Token 0's score into unit 0, token 1's into unit 1.
        let w = g.where_found.as_mut().expect("a cell map");
        w.weight = Param::from_tensor(Tensor::<2>::from_data(
            TensorData::new(vec![1.0f32, 0.0, 0.0, 0.0, 1.0, 0.0], [2, d]),
            &device,
        ));
        let (l, r) = (e(&g, &left), e(&g, &right));
        let s = |x: f32| 1.0 / (1.0 + (-x).exp());
        assert!(
            (l[0] - s(9.0)).abs() < 1e-6 && (l[1] - s(-9.0)).abs() < 1e-6,
            "{l:?}"
        );
        assert!(
            (r[0] - s(-9.0)).abs() < 1e-6 && (r[1] - s(9.0)).abs() < 1e-6,
            "{r:?}"
        );
        assert_eq!(l[2], 0.0);
    }

    #[test]
    fn with_word_pointers_the_named_words_are_read_and_the_linear_heads_are_not() {
        let device = Device::flex();
        device.seed(5);
        let cfg = TargetGroundingConfig::new(2, 2, 2)
            .with_class_words(vec![10, 11])
            .with_colour_words(vec![20, 21]);
        let g = cfg.init(&device);
        // "20 11 <pad>": colour word 20 and class word 11, each alone in its
        // kind, so each pointer's softmax has one candidate.
        let ids = Tensor::<2, Int>::from_data(TensorData::new(vec![20i64, 11, 0], [1, 3]), &device);
        let pad = crate::mask(&[false, false, true], [1, 3], &device);
        let out = g.forward(
            t3(vec![0.3; 6], [1, 3, 2], &device),
            ids,
            pad,
            t3(vec![0.0; 4], [1, 1, 4], &device),
        );
        let class = out
            .class_logits
            .into_data()
            .try_to_vec::<f32>()
            .expect("f32");
        let colour = out
            .colour_logits
            .into_data()
            .try_to_vec::<f32>()
            .expect("f32");
        assert_eq!(class, vec![0.0, 10.0]);
        assert_eq!(colour, vec![10.0, 0.0]);
    }
}
