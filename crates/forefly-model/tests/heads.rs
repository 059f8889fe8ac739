//! Action heads: shapes and ranges of every variant, the stop-gradient of
//! FGAR's route-level branch, gradient through the modulation path, and a
//! stage-2 head built on the stage-1 decoder.

use burn::tensor::{Distribution, Tensor};
use forefly_model::{ActionHeadConfig, DeviceChoice, HeadVariant};

#[test]
fn every_variant_outputs_unit_directions_and_nonnegative_magnitudes() {
    let device = DeviceChoice::Flex.device().expect("flex");
    device.seed(7);
    let (b, d) = (3, 16);
    let h_a = Tensor::<3>::random([b, 2, d], Distribution::Normal(0.0, 1.0), &device);
    let z_p = Tensor::<3>::random([b, 17, d], Distribution::Normal(0.0, 1.0), &device);
    let z_c = Tensor::<3>::random([b, 17, d], Distribution::Normal(0.0, 1.0), &device);
    for v in [
        HeadVariant::Mlp,
        HeadVariant::DirectDualFuture,
        HeadVariant::FgarNoBias,
        HeadVariant::Fgar,
    ] {
        let head = ActionHeadConfig::new(d, v).init(&device);
        let a = head.forward(h_a.clone(), z_p.clone(), z_c.clone());
        assert_eq!(a.direction.dims(), [b, 3]);
        assert_eq!(a.magnitude.dims(), [b]);
        let norms: Vec<f32> = a
            .direction
            .square()
            .sum_dim(1)
            .sqrt()
            .into_data()
            .convert::<f32>()
            .try_to_vec()
            .expect("f32");
        assert!(
            norms.iter().all(|n| (n - 1.0).abs() < 1e-5),
            "{v:?}: {norms:?}"
        );
        let m: Vec<f32> = a
            .magnitude
            .into_data()
            .convert::<f32>()
            .try_to_vec()
            .expect("f32");
        assert!(m.iter().all(|&x| x >= 0.0), "{v:?}");
        assert_eq!(
            head.route_bias(h_a.clone(), z_c.clone()).is_some(),
            v == HeadVariant::Fgar
        );
    }
}

fn grad_abs_sum(t: &Tensor<3>, grads: &burn::tensor::Gradients) -> f32 {
    t.grad(grads)
        .map_or(0.0, |g| g.abs().sum().into_scalar::<f32>())
}

#[test]
fn route_bias_is_read_only_and_modulation_gets_gradient() {
    let device = DeviceChoice::Flex.device().expect("flex").autodiff();
    device.seed(3);
    let d = 8;
    let head = ActionHeadConfig::new(d, HeadVariant::Fgar).init(&device);
    let h_a =
        Tensor::<3>::random([2, 2, d], Distribution::Normal(0.0, 1.0), &device).require_grad();
    let z_p =
        Tensor::<3>::random([2, 5, d], Distribution::Normal(0.0, 1.0), &device).require_grad();
    let z_c =
        Tensor::<3>::random([2, 5, d], Distribution::Normal(0.0, 1.0), &device).require_grad();
    // Through B^c alone: nothing reaches H^a or Ẑ^c.
    let b_c = head
        .route_bias(h_a.clone(), z_c.clone())
        .expect("FGAR has B^c");
    let grads = b_c.sum().backward();
    assert_eq!(grad_abs_sum(&h_a, &grads), 0.0);
    assert_eq!(grad_abs_sum(&z_c, &grads), 0.0);
    // Through the whole head: Ẑ^c gets gradient from the modulation path, Ẑ^p and H^a too.
    let a = head.forward(h_a.clone(), z_p.clone(), z_c.clone());
    let loss = a.direction.sum() + a.magnitude.sum();
    let grads = loss.backward();
    assert!(grad_abs_sum(&z_c, &grads) > 0.0, "modulation path");
    assert!(grad_abs_sum(&z_p, &grads) > 0.0);
    assert!(grad_abs_sum(&h_a, &grads) > 0.0);
}

#[test]
fn the_variant_is_what_was_configured() {
    let device = DeviceChoice::Flex.device().expect("flex");
    for v in [
        HeadVariant::Mlp,
        HeadVariant::DirectDualFuture,
        HeadVariant::FgarNoBias,
        HeadVariant::Fgar,
    ] {
        assert_eq!(ActionHeadConfig::new(8, v).init(&device).variant(), v);
    }
}

fn values(t: Tensor<2>) -> Vec<f32> {
    t.into_data().convert::<f32>().try_to_vec().expect("f32")
}

#[test]
fn a_head_on_the_stage1_decoder_starts_at_the_stage1_action_and_opens_its_branches() {
    use burn::optim::{GradientsParams, SgdConfig};
    let device = DeviceChoice::Flex.device().expect("flex").autodiff();
    device.seed(11);
    let (b, d) = (3, 16);
    let h_a = Tensor::<3>::random([b, 2, d], Distribution::Normal(0.0, 1.0), &device);
    let z_p = Tensor::<3>::random([b, 17, d], Distribution::Normal(0.0, 1.0), &device);
    let z_c = Tensor::<3>::random([b, 17, d], Distribution::Normal(0.0, 1.0), &device);
    let stage1 = ActionHeadConfig::new(d, HeadVariant::Mlp).init(&device);
    let before = stage1.forward(h_a.clone(), z_p.clone(), z_c.clone());
    for v in [
        HeadVariant::DirectDualFuture,
        HeadVariant::FgarNoBias,
        HeadVariant::Fgar,
    ] {
        let mut head = ActionHeadConfig::new(d, v).init_on(stage1.clone(), &device);
        assert_eq!(head.variant(), v);
        // Exactly the stage-1 action, whatever the foresight says.
        let z_p = z_p.clone().require_grad();
        let a = head.forward(h_a.clone(), z_p.clone(), z_c.clone());
        assert_eq!(
            values(a.direction.clone()),
            values(before.direction.clone()),
            "{v:?}"
        );
        assert_eq!(
            values(a.magnitude.clone().unsqueeze_dim(1)),
            values(before.magnitude.clone().unsqueeze_dim(1)),
            "{v:?}"
        );
        // Closed at first (nothing reaches the proximal latent), open after
        // one step of training.
        let loss = a.direction.sum() + a.magnitude.sum();
        let grads = loss.backward();
        assert_eq!(grad_abs_sum(&z_p, &grads), 0.0, "{v:?}");
        let mut optim = SgdConfig::new().init();
        let grads = GradientsParams::from_grads(grads, &head);
        head = optim.step(0.1, head, grads);
        let a = head.forward(h_a.clone(), z_p.clone(), z_c.clone());
        let grads = (a.direction.sum() + a.magnitude.sum()).backward();
        assert!(
            grad_abs_sum(&z_p, &grads) > 0.0,
            "{v:?}: the branch stays shut"
        );
    }
}
