//! The assembled network on the tiny preset: shapes, every ablation of
//! Tables 3 and 5, and padding honoured end to end.

mod common;

use burn::tensor::{Device, Tensor};
use common::{input, max_diff, to_device};
use forefly_model::{DeviceChoice, ForeFlyConfig, HeadVariant, ModelError};

#[test]
fn tiny_forward_shapes_for_every_ablation() {
    let device = DeviceChoice::Flex.device().expect("flex");
    for (proximal, route_critical, priming, head) in [
        (false, false, false, HeadVariant::Mlp),
        (true, false, false, HeadVariant::Fgar),
        (false, true, false, HeadVariant::Fgar),
        (true, true, false, HeadVariant::DirectDualFuture),
        (true, true, true, HeadVariant::FgarNoBias),
        (true, true, true, HeadVariant::Fgar),
    ] {
        let cfg = ForeFlyConfig::tiny()
            .with_proximal(proximal)
            .with_route_critical(route_critical)
            .with_priming(priming)
            .with_head(head);
        let model = cfg.init(&device).expect("valid");
        let out = model.forward(input(2, 6, 0, 3, 0, &device));
        assert_eq!(out.z_proximal.dims(), [2, 17, 32]);
        assert_eq!(out.z_route.dims(), [2, 17, 32]);
        assert_eq!(out.action.direction.dims(), [2, 3]);
        let zero = |t: Tensor<3>| t.abs().sum().into_scalar::<f32>() == 0.0;
        assert_eq!(zero(out.z_proximal), !proximal);
        assert_eq!(zero(out.z_route), !route_critical);
    }
}

#[test]
fn padding_the_instruction_and_the_route_memory_changes_nothing() {
    let device = DeviceChoice::Flex.device().expect("flex");
    let model = ForeFlyConfig::tiny().init(&device).expect("valid");
    let a = model.forward(input(1, 6, 0, 3, 0, &device));
    let b = model.forward(input(1, 6, 4, 3, 5, &device));
    let diff = |x: Tensor<2>, y: Tensor<2>| (x - y).abs().max().into_scalar::<f32>();
    assert!(diff(a.action.direction, b.action.direction) < 1e-4);
    let dz = (a.z_route - b.z_route).abs().max().into_scalar::<f32>();
    assert!(dz < 1e-4, "{dz}");
}

#[test]
fn the_guidance_token_steers_the_action() {
    let device = DeviceChoice::Flex.device().expect("flex");
    let model = ForeFlyConfig::tiny()
        .with_guidance_dims(6)
        .init(&device)
        .expect("valid");
    let with = |g: Option<[f32; 6]>| {
        let mut x = input(1, 6, 0, 3, 0, &device);
        x.guidance = g
            .map(|v| Tensor::from_data(burn::tensor::TensorData::new(v.to_vec(), [1, 6]), &device));
        model.forward(x).action.direction
    };
    let diff = |x: Tensor<2>, y: Tensor<2>| (x - y).abs().max().into_scalar::<f32>();
    let zeros = with(Some([0.0; 6]));
    // `None` is the zero vector; another vector changes the action.
    assert!(diff(with(None), zeros.clone()) < 1e-6);
    assert!(diff(with(Some([1.0, 0.0, 0.5, -0.5, 0.3, 1.0])), zeros) > 1e-4);
    // A network without guidance ignores the vector.
    let plain = ForeFlyConfig::tiny().init(&device).expect("valid");
    let mut x = input(1, 6, 0, 3, 0, &device);
    let a = plain.forward(x.clone()).action.direction;
    x.guidance = Some(Tensor::ones([1, 6], &device));
    assert_eq!(diff(plain.forward(x).action.direction, a), 0.0);
}

#[test]
fn the_grounding_head_reads_the_down_view_and_needs_the_presence_head() {
    let device = DeviceChoice::Flex.device().expect("flex");
    // Without the encoder's presence head the head is refused, by field.
    let e = ForeFlyConfig::tiny()
        .with_grounding(true)
        .init(&device)
        .expect_err("no presence head");
    assert!(e.to_string().contains("visual.pair_labels"), "{e}");
    let mut cfg = ForeFlyConfig::tiny().with_grounding(true);
    cfg.visual.pair_labels = 6 * cfg.grounding_colours;
    let model = cfg.init(&device).expect("valid");
    let x = input(2, 6, 0, 3, 0, &device);
    let out = model.forward(x.clone());
    let g = out.grounding.expect("a grounding head");
    assert_eq!(g.logit.dims(), [2]);
    assert_eq!(g.class_logits.dims(), [2, 6]);
    assert_eq!(g.colour_logits.dims(), [2, 8]);
    // The logit reads the down view (tokens 68..85), not the front view.
    let logit = |x: forefly_model::ForeFlyInput| {
        model
            .forward(x)
            .grounding
            .expect("head")
            .logit
            .into_data()
            .try_to_vec::<f32>()
            .expect("f32")
    };
    let base = logit(x.clone());
    let mut front = x.clone();
    front.views = front.views.clone().slice_assign(
        [0..2, 0..17, 0..32],
        Tensor::ones([2, 17, 32], &device) * 3.0,
    );
    let mut down = x.clone();
    down.views = down.views.clone().slice_assign(
        [0..2, 68..85, 0..32],
        Tensor::ones([2, 17, 32], &device) * 3.0,
    );
    let moved = |a: &[f32], b: &[f32]| {
        a.iter()
            .zip(b)
            .map(|(p, q)| (p - q).abs())
            .fold(0.0, f32::max)
    };
    assert!(moved(&base, &logit(front)) < 1e-6);
    assert!(moved(&base, &logit(down)) > 1e-4);
    // A network without the head has no grounding output.
    let plain = ForeFlyConfig::tiny().init(&device).expect("valid");
    assert!(plain.forward(x).grounding.is_none());
}

#[test]
fn presets_are_consistent() {
    for cfg in [
        ForeFlyConfig::tiny(),
        ForeFlyConfig::small(),
        ForeFlyConfig::paper(),
    ] {
        assert_eq!(cfg.visual.d_model, cfg.llm.d_model);
        cfg.llm.check().expect("valid llm");
    }
    assert_eq!(ForeFlyConfig::paper().llm.d_model, 4096);
    assert_eq!(ForeFlyConfig::paper().llm.n_layers, 32);
}

#[test]
fn an_invalid_config_in_memory_is_named_by_field_not_by_a_file() {
    let device = DeviceChoice::Flex.device().expect("flex");
    let mut cfg = ForeFlyConfig::tiny();
    cfg.visual.d_model += 1;
    let e = cfg.init(&device).expect_err("mismatched widths");
    assert!(
        matches!(&e, ModelError::InvalidConfig { field, .. } if field == "visual.d_model"),
        "{e:?}"
    );
    assert!(
        e.to_string()
            .starts_with("invalid config: visual.d_model: "),
        "{e}"
    );
    let mut cfg = ForeFlyConfig::tiny();
    cfg.visual.patch_size = 5;
    assert!(matches!(
        cfg.visual.init(&device),
        Err(ModelError::InvalidConfig { field, .. }) if field == "patch_size"
    ));
    let mut cfg = ForeFlyConfig::tiny();
    cfg.llm.n_kv_heads = 3;
    assert!(matches!(
        cfg.llm.check(),
        Err(ModelError::InvalidConfig { field, .. }) if field == "n_kv_heads"
    ));
}

/// The tiny forward on flex and on `other` agree to 1e-4.
fn agrees_with_flex_on(other: &Device) {
    use burn::module::Module;
    let flex = DeviceChoice::Flex.device().expect("flex");
    let model = ForeFlyConfig::tiny().init(&flex).expect("valid");
    let x = input(2, 5, 2, 3, 1, &flex);
    let a = model.forward(x.clone());
    let b = model.to_device(other).forward(to_device(x, other));
    let dz = max_diff(a.z_route, b.z_route.to_device(&flex));
    assert!(dz < 1e-4, "z_route, flex vs {other:?}: {dz}");
    let dp = max_diff(a.z_proximal, b.z_proximal.to_device(&flex));
    assert!(dp < 1e-4, "z_proximal, flex vs {other:?}: {dp}");
    let da = max_diff(a.action.direction, b.action.direction.to_device(&flex));
    assert!(da < 1e-4, "direction, flex vs {other:?}: {da}");
    let dm = max_diff(a.action.magnitude, b.action.magnitude.to_device(&flex));
    assert!(dm < 1e-4, "magnitude, flex vs {other:?}: {dm}");
}

#[test]
fn the_same_tiny_forward_agrees_on_flex_and_ndarray() {
    agrees_with_flex_on(&DeviceChoice::Ndarray.device().expect("ndarray"));
}

/// Built only with `--features wgpu` (CI does not build it: see
/// docs/perf.md). Runs on any adapter, Mesa's software Vulkan driver
/// (`mesa-vulkan-drivers`) included; without one the device is a typed error,
/// and the test fails saying so unless `FOREFLY_ALLOW_NO_WGPU=1`.
#[cfg(feature = "wgpu")]
#[test]
fn the_same_tiny_forward_agrees_on_flex_and_wgpu() {
    match DeviceChoice::Wgpu.device() {
        Ok(device) => agrees_with_flex_on(&device),
        Err(e) if std::env::var("FOREFLY_ALLOW_NO_WGPU").as_deref() == Ok("1") => {
            eprintln!("skipped: {e}");
        }
        Err(e) => panic!("{e} (set FOREFLY_ALLOW_NO_WGPU=1 to skip)"),
    }
}
