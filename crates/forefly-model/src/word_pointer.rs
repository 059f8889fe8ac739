//! A learned pointer at the instruction word that names one attribute of
//! the target (its class, its colour): the grounding head's open-vocabulary
//! reader (issue 17).
//!
//! ```text
//! m_{i,k} = [token_i = w_k]                       each answer's own word
//! e_{i,k} = h_{i-1} · q / √d  where Σ_k m_{i,k} = 1, else -∞
//! α = softmax_i(e_i)                              which answer word names the target
//! logit_k = β Σ_i α_i m_{i,k}
//! ```
//! The pointer scores each candidate word from the LLM's state *before* it
//! (the model is causal: `h_{i-1}` cannot see token `i`), so what it learns
//! is where in the sentence the target's word stands ("find the ... _"
//! against "past the ... _"), never which words were targets in training;
//! the answer is then the word itself. A class that was never a target in
//! training (the unseen_object split's statues and kiosks) is read like one
//! that was, where a linear head trained on the training targets alone
//! never answers it.

use burn::config::Config;
use burn::module::{Module, Param};
use burn::nn::Initializer;
use burn::tensor::activation::softmax;
use burn::tensor::{Bool, Device, Int, Tensor};

/// Configuration of [`WordPointer`].
#[derive(Config, Debug)]
pub struct WordPointerConfig {
    /// Model width `d`.
    pub d_model: usize,
    /// The token id of each answer's word, in answer order (one token a
    /// word; distinct).
    pub words: Vec<u32>,
    /// `β` at the start.
    #[config(default = 10.0)]
    pub scale: f64,
}

impl WordPointerConfig {
    /// Builds the pointer on `device`.
    pub fn init(&self, device: &Device) -> WordPointer {
        WordPointer {
            query: Initializer::Normal {
                mean: 0.0,
                std: 0.02,
            }
            .init([self.d_model], device),
            scale: Initializer::Constant { value: self.scale }.init([1], device),
            words: self.words.clone(),
        }
    }
}

/// The pointer (see the module documentation).
#[derive(Module, Debug)]
pub struct WordPointer {
    /// `q`, `[d]`.
    pub query: Param<Tensor<1>>,
    /// `β`, `[1]`.
    pub scale: Param<Tensor<1>>,
    words: Vec<u32>,
}

impl WordPointer {
    /// The answers' words (token ids).
    pub fn words(&self) -> &[u32] {
        &self.words
    }

    /// Logits of the answers. A row without any answer word answers
    /// nothing (all logits 0).
    ///
    /// # Shapes
    /// - states: the LLM's states at the instruction, `[B, L, d]`
    /// - ids: the instruction's token ids, `[B, L]`; pad `[B, L]` (`true` = pad)
    /// - output: `[B, words]`
    pub fn forward(
        &self,
        states: Tensor<3>,
        ids: Tensor<2, Int>,
        pad: Tensor<2, Bool>,
    ) -> Tensor<2> {
        let [b, l, d] = states.dims();
        let device = states.device();
        let n = self.words.len();
        let hits: Vec<Tensor<3>> = self
            .words
            .iter()
            .map(|&w| {
                ids.clone()
                    .equal_elem(w as i64)
                    .float()
                    .unsqueeze_dim::<3>(2)
            })
            .collect();
        let m = Tensor::cat(hits, 2);
        let candidate = m.clone().sum_dim(2).reshape([b, l]).greater_elem(0.5);
        let off = candidate.bool_not().bool_or(pad);
        let before = if l > 1 {
            Tensor::cat(
                vec![
                    Tensor::zeros([b, 1, d], &device),
                    states.narrow(1, 0, l - 1),
                ],
                1,
            )
        } else {
            Tensor::zeros([b, l, d], &device)
        };
        let q = self.query.val().reshape([1, d, 1]).repeat_dim(0, b);
        let e = before.matmul(q).reshape([b, l]) / (d as f64).sqrt();
        // A row without candidates weighs all its positions equally and,
        // holding no answer word, answers 0 everywhere (no NaN).
        let alpha = softmax(e.mask_fill(off, -1e9), 1);
        alpha.unsqueeze_dim::<3>(1).matmul(m).reshape([b, n]) * self.scale.val().reshape([1, 1])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::TensorData;

    fn logits(
        p: &WordPointer,
        states: Vec<f32>,
        ids: Vec<i64>,
        pad: &[bool],
        l: usize,
    ) -> Vec<f32> {
        let device = Device::flex();
        let b = pad.len() / l;
        let d = states.len() / (b * l);
        let out = p.forward(
            Tensor::<3>::from_data(TensorData::new(states, [b, l, d]), &device),
            Tensor::<2, Int>::from_data(TensorData::new(ids, [b, l]), &device),
            crate::mask(pad, [b, l], &device),
        );
        out.into_data().try_to_vec::<f32>().expect("f32")
    }

    #[test]
    fn the_word_after_the_context_it_learnt_is_the_answer_whatever_the_word() {
        let device = Device::flex();
        let mut p = WordPointerConfig::new(2, vec![7, 8, 9]).init(&device);
        // q reads the first entry of the state before a word: a context
        // with 1 there ("find the") points at the next word, 0 does not.
        p.query = Param::from_tensor(Tensor::<1>::from_data(
            TensorData::new(vec![40f32 * 2f32.sqrt(), 0.0], [2]),
            &device,
        ));
        // Sample 0: "past(0) 7 find(1) 9": the word after "find" is 9.
        // Sample 1: "find(1) 8 past(0) 7 <pad>": 8; the pad is never read.
        let states = vec![
            0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, //
            1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
        ];
        let ids = vec![1, 7, 2, 9, 2, 8, 1, 7];
        let pad = [false, false, false, false, false, false, false, true];
        let got = logits(&p, states, ids, &pad, 4);
        let want = [0.0, 0.0, 10.0, 0.0, 10.0, 0.0];
        for (g, w) in got.iter().zip(want) {
            assert!((g - w).abs() < 1e-3, "{got:?}");
        }
    }

    #[test]
    fn an_instruction_without_an_answer_word_answers_nothing() {
        let device = Device::flex();
        let p = WordPointerConfig::new(3, vec![5, 6]).init(&device);
        let got = logits(&p, vec![0.5; 2 * 3], vec![1, 2], &[false, false], 2);
        assert_eq!(got, vec![0.0, 0.0]);
        assert_eq!(p.words(), &[5, 6]);
    }
}
