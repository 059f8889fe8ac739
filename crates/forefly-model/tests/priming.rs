//! Foresight query priming and the trajectory encoder: shapes, masks
//! honoured (padding a memory does not change the output), priming off.

use burn::tensor::{Bool, Distribution, Tensor, TensorData};
use forefly_model::{
    DeviceChoice, ForesightQueriesConfig, TrajectoryEncoderConfig, body_frame_history,
};

fn max_diff(a: Tensor<3>, b: Tensor<3>) -> f32 {
    (a - b).abs().max().into_scalar::<f32>()
}

#[test]
fn padding_a_memory_does_not_change_the_primed_queries() {
    let device = DeviceChoice::Flex.device().expect("flex");
    device.seed(11);
    let d = 16;
    let q = ForesightQueriesConfig::new(d).init(&device);
    let recent = Tensor::<3>::random([1, 2 * 17, d], Distribution::Normal(0.0, 1.0), &device);
    let route = Tensor::<3>::random([1, 3, d], Distribution::Normal(0.0, 1.0), &device);
    let no_pad = |n| Tensor::<2, Bool>::from_data(TensorData::new(vec![false; n], [1, n]), &device);
    let (p1, c1) = q.forward(recent.clone(), no_pad(34), route.clone(), no_pad(3));
    assert_eq!(p1.dims(), [1, 17, d]);
    assert_eq!(c1.dims(), [1, 17, d]);
    // The same memories padded with garbage slots, masked.
    let junk = |n| Tensor::<3>::random([1, n, d], Distribution::Normal(5.0, 3.0), &device);
    let mask = |valid: usize, total: usize| {
        Tensor::<2, Bool>::from_data(
            TensorData::new(
                (0..total).map(|i| i >= valid).collect::<Vec<_>>(),
                [1, total],
            ),
            &device,
        )
    };
    let (p2, c2) = q.forward(
        Tensor::cat(vec![recent, junk(51)], 1),
        mask(34, 85),
        Tensor::cat(vec![route, junk(5)], 1),
        mask(3, 8),
    );
    assert!(max_diff(p1, p2) < 1e-5);
    assert!(max_diff(c1, c2) < 1e-5);
}

#[test]
fn without_priming_the_queries_ignore_the_memories() {
    let device = DeviceChoice::Flex.device().expect("flex");
    let q = ForesightQueriesConfig::new(8)
        .with_n_proximal(3)
        .with_n_route(2)
        .with_priming(false)
        .init(&device);
    let pad =
        |n| Tensor::<2, Bool>::from_data(TensorData::new(vec![false; n], [2, n / 2]), &device);
    let (p, c) = q.forward(
        Tensor::<3>::random([2, 5, 8], Distribution::Normal(0.0, 1.0), &device),
        pad(10),
        Tensor::<3>::random([2, 4, 8], Distribution::Normal(0.0, 1.0), &device),
        pad(8),
    );
    assert_eq!(
        max_diff(p, q.proximal.val().unsqueeze::<3>().repeat_dim(0, 2)),
        0.0
    );
    assert_eq!(c.dims(), [2, 2, 8]);
}

#[test]
fn trajectories_are_in_the_body_frame_and_padded_slots_are_zero() {
    // Facing +y at (10, 0, 5): a point 3 m behind along -y is (-3, 0, 0).
    let (c, m) = body_frame_history(
        &[[10.0, -3.0, 5.0], [10.0, 0.0, 5.0]],
        [10.0, 0.0, 5.0],
        std::f64::consts::FRAC_PI_2,
        4,
    );
    assert_eq!(m, vec![true, true, false, false]);
    assert!((c[6] + 3.0).abs() < 1e-12 && c[7].abs() < 1e-12 && c[8] == 0.0);
    assert_eq!(&c[9..], &[0.0, 0.0, 0.0]);
    let device = DeviceChoice::Flex.device().expect("flex");
    let enc = TrajectoryEncoderConfig::new(8)
        .with_max_points(4)
        .init(&device);
    let (points, pad) = enc.batch(&[(c, m)], &device);
    let tokens = enc.forward(points, pad);
    assert_eq!(tokens.dims(), [1, 4, 8]);
    let first: f32 = tokens.narrow(1, 0, 2).abs().sum().into_scalar();
    assert_eq!(first, 0.0);
}

#[test]
fn priming_started_closed_passes_the_queries_through_then_opens() {
    use burn::optim::{GradientsParams, SgdConfig};
    let device = DeviceChoice::Flex.device().expect("flex").autodiff();
    device.seed(5);
    let d = 16;
    let mut q = ForesightQueriesConfig::new(d)
        .with_n_proximal(3)
        .with_n_route(2)
        .init(&device)
        .with_priming_closed(&device);
    let no_pad = |n| Tensor::<2, Bool>::from_data(TensorData::new(vec![false; n], [1, n]), &device);
    let recent =
        Tensor::<3>::random([1, 6, d], Distribution::Normal(0.0, 1.0), &device).require_grad();
    let route =
        Tensor::<3>::random([1, 4, d], Distribution::Normal(0.0, 1.0), &device).require_grad();
    let forward = |q: &forefly_model::ForesightQueries| {
        q.forward(recent.clone(), no_pad(6), route.clone(), no_pad(4))
    };
    // Exactly the learnable queries, whatever the memories hold.
    let (p, c) = forward(&q);
    let unprimed = |t: Tensor<2>| t.unsqueeze::<3>().into_data();
    assert_eq!(p.clone().into_data(), unprimed(q.proximal.val()));
    assert_eq!(c.clone().into_data(), unprimed(q.route.val()));
    let grads = (p.powf_scalar(2.0).sum() + c.powf_scalar(2.0).sum()).backward();
    let reach = |m: &Tensor<3>, g: &burn::tensor::Gradients| {
        m.grad(g)
            .map_or(0.0, |g| g.abs().sum().into_scalar::<f32>())
    };
    assert_eq!(reach(&recent, &grads), 0.0);
    assert_eq!(reach(&route, &grads), 0.0);
    // One optimiser step opens both attentions.
    let mut optim = SgdConfig::new().init();
    let params = GradientsParams::from_grads(grads, &q);
    q = optim.step(0.1, q, params);
    let (p, c) = forward(&q);
    let grads = (p.powf_scalar(2.0).sum() + c.powf_scalar(2.0).sum()).backward();
    assert!(
        reach(&recent, &grads) > 0.0,
        "the recent-memory priming stays shut"
    );
    assert!(
        reach(&route, &grads) > 0.0,
        "the route-memory priming stays shut"
    );
}
