//! LoRA on the tiny Llama: the adapted model starts as the base one, only
//! the adapters train, and the counts are exact.

use std::path::Path;

use forefly_model::{DeviceChoice, LoraConfig, ModelError, load_llama, param_counts};

#[test]
fn lora_starts_at_the_base_model_and_only_adapters_train() {
    // Training state lives in the tensors of an autodiff device.
    let device = DeviceChoice::Flex.device().expect("flex").autodiff();
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/llama-tiny");
    let (_, base) = load_llama(&dir, &device).expect("loads");
    let before = param_counts(&base);
    assert_eq!(before.trainable, before.total);
    let tokens = [1i64, 5, 9, 3];
    let want = base.token_logits(&tokens, &device).expect("forward");
    let adapted = base
        .with_lora(&LoraConfig::new().with_rank(2))
        .expect("lora");
    let got = adapted.token_logits(&tokens, &device).expect("forward");
    let d = got
        .iter()
        .flatten()
        .zip(want.iter().flatten())
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(d < 1e-6, "B = 0 at start: {d}");
    let after = param_counts(&adapted);
    // Per layer, rank 2: q (32x2 + 2x32) + k (32x2 + 2x16) + v (same) + o (32x2 + 2x32) = 448; 2 layers.
    assert_eq!(after.trainable, 2 * 448, "{after:?}");
    assert_eq!(after.total, before.total + 2 * 448);
    let with_mlp = load_llama(&dir, &device)
        .expect("loads")
        .1
        .with_lora(&LoraConfig::new().with_rank(2).with_mlp(true))
        .expect("lora");
    // + gate (32x2 + 2x64) + up (same) + down (64x2 + 2x32) = 576 per layer.
    assert_eq!(param_counts(&with_mlp).trainable, 2 * (448 + 576));
    assert!(
        load_llama(&dir, &device)
            .expect("loads")
            .1
            .with_lora(&LoraConfig::new().with_rank(0))
            .is_err()
    );
}

#[test]
fn rank_zero_is_an_invalid_config() {
    let device = DeviceChoice::Flex.device().expect("flex");
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/llama-tiny");
    let (_, base) = load_llama(&dir, &device).expect("loads");
    assert!(matches!(
        base.with_lora(&LoraConfig::new().with_rank(0)),
        Err(ModelError::InvalidConfig { field, .. }) if field == "lora.rank"
    ));
}
