//! The instruction tokenizer: `ℓ` of the paper's eq. `wam_factorization`,
//! tokenized with Hugging Face's `tokenizers` from a `tokenizer.json`, then
//! embedded by the LLM's token embedding.
//!
//! [`InstructionTokenizer::builtin`] is a byte-level BPE (434 entries: the
//! trainer, asked for at most 512, ran out of pairs seen twice; it fits the
//! `tiny` preset's vocabulary of 512) trained on the built-in world's
//! training instructions by `cargo xtask train-tokenizer`; byte-level means
//! any text, including words it never saw (the held-out target classes),
//! encodes without an unknown token.

use std::path::{Path, PathBuf};

use burn::tensor::{Bool, Device, Int, Tensor, TensorData};

use crate::error::{ModelError, Result};

/// The committed tokenizer (see `assets/README.md`).
const BUILTIN: &[u8] = include_bytes!("../assets/tokenizer.json");

/// The padding token every ForeFly tokenizer must define.
pub const PAD_TOKEN: &str = "<pad>";

/// A `tokenizer.json` plus the padding id ForeFly batches use.
#[derive(Debug, Clone)]
pub struct InstructionTokenizer {
    inner: tokenizers::Tokenizer,
    pad_id: u32,
}

impl InstructionTokenizer {
    /// Reads a `tokenizer.json` (Hugging Face format) that defines `<pad>`.
    pub fn from_file(path: &Path) -> Result<Self> {
        let bytes = forefly_metrics::read_regular_text(path).map_err(|source| ModelError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_bytes(bytes.as_bytes(), path)
    }

    /// The tokenizer trained on the built-in world's instructions.
    pub fn builtin() -> Result<Self> {
        Self::from_bytes(BUILTIN, Path::new("<builtin tokenizer.json>"))
    }

    fn from_bytes(bytes: &[u8], path: &Path) -> Result<Self> {
        let err = |message: String| ModelError::Tokenizer {
            path: PathBuf::from(path),
            message,
        };
        let inner = tokenizers::Tokenizer::from_bytes(bytes).map_err(|e| err(e.to_string()))?;
        let pad_id = inner
            .token_to_id(PAD_TOKEN)
            .ok_or_else(|| err(format!("defines no `{PAD_TOKEN}` token")))?;
        Ok(Self { inner, pad_id })
    }

    /// Number of ids, added tokens included; the LLM's vocabulary must be at
    /// least this large.
    pub fn vocab_size(&self) -> usize {
        self.inner.get_vocab_size(true)
    }

    /// The id of `<pad>`.
    pub fn pad_id(&self) -> u32 {
        self.pad_id
    }

    /// Token ids of one instruction.
    pub fn encode(&self, text: &str) -> Result<Vec<u32>> {
        let enc = self
            .inner
            .encode(text, false)
            .map_err(|e| ModelError::Tokenizer {
                path: PathBuf::from("<encode>"),
                message: e.to_string(),
            })?;
        Ok(enc.get_ids().to_vec())
    }

    /// The text of token ids.
    pub fn decode(&self, ids: &[u32]) -> Result<String> {
        self.inner
            .decode(ids, true)
            .map_err(|e| ModelError::Tokenizer {
                path: PathBuf::from("<decode>"),
                message: e.to_string(),
            })
    }

    /// A right-padded batch: ids `[B, L]` and padding `[B, L]` (`true` =
    /// pad), `L` the longest instruction truncated to `max_len` tokens.
    /// Every row keeps at least one token (an empty text gives one `<pad>`
    /// marked as padding, which the LLM's masks ignore).
    ///
    /// # Shapes
    /// `texts.len() = B` -> (`[B, L]`, `[B, L]`).
    pub fn batch(
        &self,
        texts: &[&str],
        max_len: usize,
        device: &Device,
    ) -> Result<(Tensor<2, Int>, Tensor<2, Bool>)> {
        let rows = texts
            .iter()
            .map(|t| {
                self.encode(t).map(|mut ids| {
                    ids.truncate(max_len.max(1));
                    ids
                })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(pad_rows(&rows, self.pad_id, device))
    }
}

/// Right-pads `rows` with `pad` into `[B, L]` ids and a `[B, L]` mask.
///
/// # Shapes
/// `rows.len() = B` -> (`[B, L]`, `[B, L]`), `L = max(1, longest row)`.
pub(crate) fn pad_rows(
    rows: &[Vec<u32>],
    pad: u32,
    device: &Device,
) -> (Tensor<2, Int>, Tensor<2, Bool>) {
    let b = rows.len();
    let l = rows.iter().map(Vec::len).max().unwrap_or(0).max(1);
    let mut ids = Vec::with_capacity(b * l);
    let mut mask = Vec::with_capacity(b * l);
    for r in rows {
        for j in 0..l {
            ids.push(i64::from(r.get(j).copied().unwrap_or(pad)));
            mask.push(j >= r.len());
        }
    }
    (
        Tensor::from_data(TensorData::new(ids, [b, l]), device),
        crate::mask::mask(&mask, [b, l], device),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_round_trips_world_text_and_unseen_words() {
        let tok = InstructionTokenizer::builtin().expect("builtin");
        assert_eq!(tok.vocab_size(), 434);
        assert_eq!(tok.pad_id(), 0);
        for text in [
            "Take off and fly along the street, turn left at the red car.",
            "Lift off and fly ahead, and look for the golden statue beside the kiosk.",
            "ünïcode ✈ 42",
        ] {
            let ids = tok.encode(text).expect("encode");
            assert!(ids.iter().all(|&i| (i as usize) < tok.vocab_size()));
            assert!(!ids.contains(&tok.pad_id()));
            assert_eq!(tok.decode(&ids).expect("decode"), text);
        }
        // The ids Hugging Face's Python `tokenizers` 0.23.3 gives for the same
        // file: the Rust and Python implementations agree.
        assert_eq!(
            tok.encode("Take off and fly along the street, turn left at the red car.")
                .expect("encode"),
            [
                318, 294, 263, 321, 371, 259, 275, 12, 283, 305, 266, 259, 390, 295, 14
            ]
        );
        assert_eq!(
            tok.encode("Lift off and fly ahead, and look for the golden statue beside the kiosk.")
                .expect("encode"),
            [
                375, 294, 263, 321, 374, 12, 263, 345, 344, 259, 299, 76, 68, 419, 428, 284, 69,
                83, 73, 68, 69, 259, 433, 14
            ]
        );
        // Words of the training instructions are single tokens (BPE merged them).
        assert_eq!(tok.encode(" street").expect("encode").len(), 1);
        assert_eq!(tok.encode(" left").expect("encode").len(), 1);
    }

    #[test]
    fn batch_pads_on_the_right_and_masks() {
        let tok = InstructionTokenizer::builtin().expect("builtin");
        let device = Device::flex();
        let a = tok.encode("turn left").expect("encode");
        let (ids, pad) = tok
            .batch(&["turn left", "", "turn left at the bus"], 64, &device)
            .expect("batch");
        let [b, l] = ids.dims();
        assert_eq!(b, 3);
        let ids: Vec<i64> = ids.into_data().convert::<i64>().try_to_vec().expect("ids");
        let pad: Vec<bool> = pad.into_data().try_to_vec().expect("pad");
        assert_eq!(
            &ids[..a.len()],
            a.iter().map(|&i| i64::from(i)).collect::<Vec<_>>()
        );
        assert!(pad[..a.len()].iter().all(|p| !p) && pad[a.len()..l].iter().all(|&p| p));
        assert!(pad[l..2 * l].iter().all(|&p| p));
        assert!(ids[l..2 * l].iter().all(|&i| i == 0));
        let (ids, _) = tok
            .batch(&["turn left at the bus"], 2, &device)
            .expect("batch");
        assert_eq!(ids.dims(), [1, 2]);
    }

    #[test]
    fn bad_files_are_typed_errors() {
        let dir = std::env::temp_dir().join(format!("forefly-tok-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let missing = dir.join("none.json");
        assert!(matches!(
            InstructionTokenizer::from_file(&missing),
            Err(ModelError::Io { path, .. }) if path == missing
        ));
        let bad = dir.join("bad.json");
        std::fs::write(&bad, b"{\"model\": 3").expect("write");
        assert!(matches!(
            InstructionTokenizer::from_file(&bad),
            Err(ModelError::Tokenizer { path, .. }) if path == bad
        ));
        // A valid tokenizer without `<pad>`.
        let nopad = dir.join("nopad.json");
        let text = String::from_utf8(BUILTIN.to_vec())
            .expect("utf8")
            .replace("<pad>", "<nothing>");
        std::fs::write(&nopad, text).expect("write");
        let e = InstructionTokenizer::from_file(&nopad).expect_err("no pad");
        assert!(e.to_string().contains("<pad>"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
