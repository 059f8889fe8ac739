#!/usr/bin/env python3
"""Builds the tiny Hugging Face Llama checkpoints that forefly-model is tested against.

Writes, under crates/forefly-model/tests/fixtures/:
  llama-tiny/          config.json + model.safetensors (GQA: 4 query heads, 2 key/value heads)
  llama-tiny-sharded/  the same weights as model-0000k-of-0000n.safetensors + model.safetensors.index.json
  llama-tied/          a second model with tie_word_embeddings = true (no lm_head.weight)
  logits.json          {"<model>": {"tokens": [...], "logits": [[...vocab...], ...]}} from transformers

Needs torch, transformers and safetensors (pip). Deterministic: torch.manual_seed(0).
Usage: python3 scripts/make_llama_fixture.py
"""

import json
import os
import shutil

import torch
import transformers
from transformers import LlamaConfig, LlamaForCausalLM

OUT = os.path.join(os.path.dirname(__file__), "..", "crates", "forefly-model", "tests", "fixtures")
TOKENS = [1, 5, 9, 3, 7, 100, 2, 64, 127, 0]


def build(name, tied, vocab, hidden, inter, layers, heads, kv_heads, seed):
    torch.manual_seed(seed)
    cfg = LlamaConfig(
        vocab_size=vocab,
        hidden_size=hidden,
        intermediate_size=inter,
        num_hidden_layers=layers,
        num_attention_heads=heads,
        num_key_value_heads=kv_heads,
        max_position_embeddings=64,
        rms_norm_eps=1e-5,
        rope_theta=10000.0,
        tie_word_embeddings=tied,
        initializer_range=0.2,
        attention_bias=False,
        mlp_bias=False,
    )
    model = LlamaForCausalLM(cfg).eval().to(torch.float32)
    # Non-trivial norm weights, so a missing or mis-mapped gamma shows.
    with torch.no_grad():
        for n, p in model.named_parameters():
            if n.endswith("norm.weight"):
                p.copy_(1.0 + 0.1 * torch.randn_like(p))
    path = os.path.join(OUT, name)
    shutil.rmtree(path, ignore_errors=True)
    model.save_pretrained(path, safe_serialization=True)
    tokens = [t for t in TOKENS if t < vocab]
    with torch.no_grad():
        logits = model(torch.tensor([tokens])).logits[0]
    return model, {"tokens": tokens, "logits": [[round(float(x), 7) for x in row] for row in logits]}


def main():
    os.makedirs(OUT, exist_ok=True)
    out = {"transformers": transformers.__version__, "torch": torch.__version__}
    model, out["llama-tiny"] = build("llama-tiny", False, 128, 32, 64, 2, 4, 2, 0)
    sharded = os.path.join(OUT, "llama-tiny-sharded")
    shutil.rmtree(sharded, ignore_errors=True)
    model.save_pretrained(sharded, safe_serialization=True, max_shard_size="40KB")
    _, out["llama-tied"] = build("llama-tied", True, 64, 16, 48, 1, 2, 1, 1)
    with open(os.path.join(OUT, "logits.json"), "w") as f:
        json.dump(out, f)
    print("wrote", OUT)


if __name__ == "__main__":
    main()
