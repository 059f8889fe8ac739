//! The visual encoder: 17 tokens per view at both camera sizes, view
//! embeddings, and no gradient once frozen.

use burn::tensor::{Distribution, Tensor};
use forefly_model::{DeviceChoice, TOKENS_PER_VIEW, VisualEncoderConfig};

#[test]
fn seventeen_tokens_per_view_at_32_and_48_pixels() {
    let device = DeviceChoice::Flex.device().expect("flex");
    for (size, patch) in [(32, 8), (48, 8), (48, 12)] {
        let enc = VisualEncoderConfig::new(size, patch, 16, 1, 2, 24)
            .init(&device)
            .expect("valid");
        let x = Tensor::<5>::random(
            [2, 5, 3, size, size],
            Distribution::Uniform(0.0, 1.0),
            &device,
        );
        assert_eq!(enc.forward(x).dims(), [2, 5, TOKENS_PER_VIEW, 24]);
    }
    assert!(
        VisualEncoderConfig::new(32, 5, 16, 1, 2, 24)
            .init(&device)
            .is_err()
    );
    assert!(
        VisualEncoderConfig::new(32, 16, 16, 1, 2, 24)
            .init(&device)
            .is_err(),
        "2x2 grid is too small"
    );
}

#[test]
fn views_differ_only_by_their_embedding() {
    let device = DeviceChoice::Flex.device().expect("flex");
    let enc = VisualEncoderConfig::new(32, 8, 16, 1, 2, 8)
        .init(&device)
        .expect("valid");
    let img = Tensor::<4>::random([1, 3, 32, 32], Distribution::Uniform(0.0, 1.0), &device);
    let same = Tensor::stack::<5>(vec![img.clone(), img], 1);
    let out = enc.forward(same);
    let diff = out.clone().narrow(1, 0, 1) - out.narrow(1, 1, 1);
    // Identical images: the difference is the same vector on all 17 tokens.
    let first = diff.clone().narrow(2, 0, 1).repeat_dim(2, TOKENS_PER_VIEW);
    assert!((diff - first).abs().max().into_scalar::<f32>() < 1e-5);
}

#[test]
fn a_frozen_encoder_gets_no_gradient() {
    let device = DeviceChoice::Flex.device().expect("flex").autodiff();
    let enc = VisualEncoderConfig::new(32, 8, 16, 1, 2, 8)
        .init(&device)
        .expect("valid")
        .frozen();
    let x = Tensor::<5>::random([1, 1, 3, 32, 32], Distribution::Uniform(0.0, 1.0), &device)
        .require_grad();
    let grads = enc.forward(x.clone()).sum().backward();
    assert!(x.grad(&grads).is_some(), "the input still gets gradient");
    use burn::module::{Module, ModuleVisitor, Param};
    struct AnyGrad<'a>(&'a burn::tensor::Gradients, bool);
    impl ModuleVisitor for AnyGrad<'_> {
        fn visit_float<const D: usize>(&mut self, p: &Param<Tensor<D>>) {
            self.1 |= p.val().grad(self.0).is_some();
        }
    }
    let mut v = AnyGrad(&grads, false);
    enc.visit(&mut v);
    assert!(!v.1, "no parameter of a frozen encoder has a gradient");
    // The same check sees the gradients of a trainable encoder.
    let live = VisualEncoderConfig::new(32, 8, 16, 1, 2, 8)
        .init(&device)
        .expect("valid");
    let grads = live.forward(x).sum().backward();
    let mut v = AnyGrad(&grads, false);
    live.visit(&mut v);
    assert!(v.1);
}
