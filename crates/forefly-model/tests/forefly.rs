//! The assembled network on the tiny preset: shapes, every ablation of
//! Tables 3 and 5, and padding honoured end to end.

use burn::tensor::{Bool, Distribution, Int, Tensor, TensorData};
use forefly_model::{DeviceChoice, ForeFlyConfig, ForeFlyInput, HeadVariant};

fn input(
    b: usize,
    instr: usize,
    pad_instr: usize,
    route: usize,
    pad_route: usize,
    device: &burn::tensor::Device,
) -> ForeFlyInput {
    let d = 32;
    let mask = |valid: usize, total: usize| {
        let v: Vec<bool> = (0..b * total).map(|i| i % total >= valid).collect();
        Tensor::<2, Bool>::from_data(TensorData::new(v, [b, total]), device)
    };
    let ids: Vec<i64> = (0..b * (instr + pad_instr))
        .map(|i| {
            if i % (instr + pad_instr) < instr {
                3 + (i % 7) as i64
            } else {
                0
            }
        })
        .collect();
    device.seed(5);
    let views = Tensor::<3>::random([b, 85, d], Distribution::Normal(0.0, 1.0), device);
    let recent = Tensor::<3>::random([b, 2 * 17, d], Distribution::Normal(0.0, 1.0), device);
    let route_t = Tensor::<3>::random([b, route, d], Distribution::Normal(0.0, 1.0), device);
    let traj = Tensor::<3>::random([b, 16, 3], Distribution::Normal(0.0, 1.0), device);
    let route_all = if pad_route == 0 {
        route_t
    } else {
        let junk = Tensor::<3>::random([b, pad_route, d], Distribution::Normal(3.0, 2.0), device);
        Tensor::cat(vec![route_t, junk], 1)
    };
    ForeFlyInput {
        instruction: Tensor::<2, Int>::from_data(
            TensorData::new(ids, [b, instr + pad_instr]),
            device,
        ),
        instruction_pad: mask(instr, instr + pad_instr),
        trajectory: traj,
        trajectory_pad: mask(10, 16),
        views,
        recent,
        recent_pad: mask(34, 34),
        route: route_all,
        route_pad: mask(route, route + pad_route),
    }
}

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
fn the_same_tiny_forward_agrees_on_flex_and_ndarray() {
    use burn::module::Module;
    let flex = DeviceChoice::Flex.device().expect("flex");
    let ndarray = DeviceChoice::Ndarray.device().expect("ndarray");
    let model = ForeFlyConfig::tiny().init(&flex).expect("valid");
    let x = input(2, 5, 2, 3, 1, &flex);
    let a = model.forward(x.clone());
    let on_nd = model.to_device(&ndarray);
    let move_input = |x: ForeFlyInput| ForeFlyInput {
        instruction: x.instruction.to_device(&ndarray),
        instruction_pad: x.instruction_pad.to_device(&ndarray),
        trajectory: x.trajectory.to_device(&ndarray),
        trajectory_pad: x.trajectory_pad.to_device(&ndarray),
        views: x.views.to_device(&ndarray),
        recent: x.recent.to_device(&ndarray),
        recent_pad: x.recent_pad.to_device(&ndarray),
        route: x.route.to_device(&ndarray),
        route_pad: x.route_pad.to_device(&ndarray),
    };
    let b = on_nd.forward(move_input(x));
    let host =
        |t: Tensor<3>| -> Vec<f32> { t.into_data().convert::<f32>().try_to_vec().expect("f32") };
    let (za, zb) = (host(a.z_route), host(b.z_route));
    let d = za
        .iter()
        .zip(&zb)
        .map(|(p, q)| (p - q).abs())
        .fold(0.0f32, f32::max);
    assert!(d < 1e-4, "flex vs ndarray: {d}");
    let host2 =
        |t: Tensor<2>| -> Vec<f32> { t.into_data().convert::<f32>().try_to_vec().expect("f32") };
    let (da, db) = (host2(a.action.direction), host2(b.action.direction));
    assert!(da.iter().zip(&db).all(|(p, q)| (p - q).abs() < 1e-4));
}
