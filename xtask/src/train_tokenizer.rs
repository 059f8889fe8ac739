//! `cargo xtask train-tokenizer`: trains the built-in instruction tokenizer,
//! a byte-level BPE (Hugging Face `tokenizers`' trainer), on the instructions
//! of the world's training episodes (`seen` maps, training targets only: the
//! held-out classes of `unseen_object` are never seen, and still encode, byte
//! by byte). The committed `crates/forefly-model/assets/tokenizer.json` is
//! this command's output with its defaults.

use std::path::PathBuf;

use anyhow::{Context, Result, anyhow};
use forefly_metrics::Split;
use forefly_model::PAD_TOKEN;
use forefly_sim::{Purpose, WorldCache};
use tokenizers::models::bpe::{BPE, BpeTrainerBuilder};
use tokenizers::pre_tokenizers::byte_level::ByteLevel;
use tokenizers::{AddedToken, TokenizerBuilder};

use crate::cli::progress;

#[derive(clap::Args, Debug)]
pub(crate) struct Args {
    /// Training episodes whose instructions form the corpus.
    #[arg(long, default_value_t = 640)]
    episodes: usize,
    /// Vocabulary size, `<pad>` and the 256 bytes included.
    #[arg(long, default_value_t = 512)]
    vocab: usize,
    /// Output `tokenizer.json`.
    #[arg(long, default_value = "crates/forefly-model/assets/tokenizer.json")]
    out: PathBuf,
}

/// The instructions of the first `n` training episodes.
pub(crate) fn training_instructions(n: usize) -> Result<Vec<String>> {
    let mut worlds = WorldCache::default();
    let bar = progress(n, "instructions");
    let mut out = Vec::with_capacity(n);
    for k in 0..n {
        let (_, spec) = worlds
            .episode(Split::Seen, Purpose::Train, k)
            .with_context(|| format!("training episode {k}"))?;
        out.push(spec.instruction);
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok(out)
}

pub(crate) fn run(args: &Args) -> Result<()> {
    // The largest vocabulary a model config accepts (docs/limits.md).
    const MAX_VOCAB: usize = 1 << 21;
    if !(257 + 1..=MAX_VOCAB).contains(&args.vocab) {
        anyhow::bail!(
            "--vocab {} is out of range: 258 (<pad> + 256 bytes + 1 merge) to {MAX_VOCAB}",
            args.vocab
        );
    }
    let corpus = training_instructions(args.episodes)?;
    let byte_level = ByteLevel::new(false, true, true);
    let mut trainer = BpeTrainerBuilder::new()
        .vocab_size(args.vocab)
        .min_frequency(2)
        .show_progress(false)
        .special_tokens(vec![AddedToken::from(PAD_TOKEN, true)])
        .initial_alphabet(ByteLevel::alphabet().into_iter().collect())
        .build();
    let mut tokenizer = TokenizerBuilder::new()
        .with_model(BPE::default())
        .with_normalizer(None::<tokenizers::NormalizerWrapper>)
        .with_pre_tokenizer(Some(byte_level))
        .with_post_processor(Some(byte_level))
        .with_decoder(Some(byte_level))
        .build()
        .map_err(|e| anyhow!("building the tokenizer: {e}"))?;
    tokenizer
        .train(&mut trainer, corpus.iter())
        .map_err(|e| anyhow!("training the tokenizer: {e}"))?;
    if let Some(dir) = args.out.parent()
        && !dir.as_os_str().is_empty()
    {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    tokenizer
        .save(&args.out, true)
        .map_err(|e| anyhow!("writing {}: {e}", args.out.display()))?;
    eprintln!(
        "{}: {} entries from {} instructions",
        args.out.display(),
        tokenizer.get_vocab_size(true),
        corpus.len()
    );
    Ok(())
}
