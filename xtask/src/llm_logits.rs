//! `cargo xtask llm-logits --model DIR --tokens 1,2,3`: the logits of a
//! Hugging Face Llama checkpoint for one token sequence, as
//! `{"logits": [[...vocab...], ...]}` on stdout (one row per position), so a
//! converted checkpoint can be checked against transformers.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use forefly_model::{DeviceChoice, load_llama};
use serde_json::json;

#[derive(clap::Args, Debug)]
pub(crate) struct Args {
    /// Folder with config.json and model.safetensors (or a sharded index).
    #[arg(long)]
    model: PathBuf,
    /// Comma-separated token ids.
    #[arg(long, value_delimiter = ',', num_args = 1..)]
    tokens: Vec<i64>,
    /// Backend: flex, ndarray or wgpu.
    #[arg(long, default_value = "flex")]
    device: String,
}

pub(crate) fn run(args: &Args) -> Result<()> {
    if args.tokens.is_empty() {
        bail!("--tokens: give at least one token id (e.g. --tokens 1,2,3)");
    }
    let device = args.device.parse::<DeviceChoice>()?.device()?;
    let (cfg, model) = load_llama(&args.model, &device)
        .with_context(|| format!("loading {}", args.model.display()))?;
    eprintln!(
        "{}: {} layers, d = {}, {} heads ({} key/value), vocab {}",
        args.model.display(),
        cfg.n_layers,
        cfg.d_model,
        cfg.n_heads,
        cfg.n_kv_heads,
        cfg.vocab_size
    );
    let logits = model.token_logits(&args.tokens, &device)?;
    println!("{}", json!({ "logits": logits }));
    Ok(())
}
