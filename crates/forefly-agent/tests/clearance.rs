//! The clearance entries of the guidance token: the width a network reads
//! says whether it has them, a batch turns each state's measured headings
//! into the frame of its actions, and features without them are refused.

use forefly_agent::{
    AgentError, BatchShape, CLEARANCE_DIMS, CLEARANCE_VALUES, EpisodeFeatures, EpisodeView,
    GuidanceConfig, LandingNotice, clearance_in_frame, guidance, make_batch, start_bearing,
};
use forefly_data::PoseRecord;
use forefly_data::{SampleConfig, build_samples};
use forefly_model::{DeviceChoice, TrajectoryEncoderConfig};

const D: usize = 4;
const TARGET: [f64; 3] = [60.0, 80.0, 1.0];

/// 30 m east, then 30 m north, yawed along each leg.
fn flight() -> Vec<PoseRecord> {
    let east = (0..11).map(|k| PoseRecord {
        position: [3.0 * k as f64, 0.0, 30.0],
        yaw_rad: 0.0,
    });
    let north = (1..11).map(|k| PoseRecord {
        position: [30.0, 3.0 * k as f64, 30.0],
        yaw_rad: std::f64::consts::FRAC_PI_2,
    });
    east.chain(north).collect()
}

#[test]
fn the_guidance_width_says_which_level_and_whether_clearance_is_read() {
    for (dims, landing, clearance) in [
        (5, LandingNotice::None, false),
        (6, LandingNotice::Ideal, false),
        (5 + CLEARANCE_DIMS, LandingNotice::None, true),
        (6 + CLEARANCE_DIMS, LandingNotice::Ideal, true),
    ] {
        let shape = BatchShape::for_guidance_dims(dims).expect("a known width");
        assert_eq!(shape.guidance.map(|g| g.landing), Some(landing), "{dims}");
        assert_eq!((shape.clearance, shape.guidance_dims()), (clearance, dims));
    }
    let none = BatchShape::for_guidance_dims(0).expect("no guidance");
    assert_eq!(
        (none.guidance, none.clearance, none.guidance_dims()),
        (None, false, 0)
    );
    let e = BatchShape::for_guidance_dims(7).expect_err("no such width");
    assert!(matches!(e, AgentError::GuidanceDims { got: 7, .. }), "{e}");
}

#[test]
fn a_batch_ends_each_guidance_vector_with_the_clearance_in_the_action_frame() {
    let device = DeviceChoice::Flex.device().expect("flex");
    let poses = flight();
    let steps = poses.len();
    let samples = build_samples("e", &poses, &SampleConfig::default()).expect("samples");
    // Frame t's heading k measures (t + k) / 64: every value says where
    // it came from.
    let measured: Vec<f32> = (0..steps * CLEARANCE_VALUES)
        .map(|i| (i / CLEARANCE_VALUES + i % CLEARANCE_VALUES) as f32 / 64.0)
        .collect();
    let bare =
        EpisodeFeatures::from_values(steps, D, vec![0.5; steps * 5 * 17 * D]).expect("valid");
    let feats = bare
        .clone()
        .with_clearance(measured.clone())
        .expect("clearance");
    let positions: Vec<[f64; 3]> = poses.iter().map(|p| p.position).collect();
    let yaws: Vec<f64> = poses.iter().map(|p| p.yaw_rad).collect();
    let tokens = [5u32, 6];
    let ep = EpisodeView {
        tokens: &tokens,
        positions: &positions,
        yaws: &yaws,
        target: TARGET,
        features: &feats,
        phrase: None,
    };
    let without = EpisodeView {
        features: &bare,
        ..ep
    };
    let shape = BatchShape::for_guidance_dims(5 + CLEARANCE_DIMS).expect("width");
    shape.check(&ep, "e").expect("features with clearance");
    let traj = TrajectoryEncoderConfig::new(D)
        .with_max_points(8)
        .init(&device);
    let picks = [0, 5, samples.len() - 1];
    let items: Vec<_> = picks.iter().map(|&i| (ep, &samples[i])).collect();
    let g = make_batch(&items, &traj, shape, &device)
        .input
        .guidance
        .expect("guidance");
    let width = 5 + CLEARANCE_DIMS;
    assert_eq!(g.dims(), [picks.len(), width]);
    let g: Vec<f32> = g.into_data().convert::<f32>().try_to_vec().expect("f32");
    let cfg = GuidanceConfig {
        landing: LandingNotice::None,
        ..GuidanceConfig::default()
    };
    let bearing = start_bearing(positions[0], TARGET);
    for (row, &i) in picks.iter().enumerate() {
        let t = samples[i].t;
        let aids = guidance(positions[0], TARGET, positions[t], yaws[t], &cfg);
        let values = &measured[t * CLEARANCE_VALUES..(t + 1) * CLEARANCE_VALUES];
        let turned = clearance_in_frame(values, bearing - yaws[t]);
        let got = &g[row * width..(row + 1) * width];
        assert_eq!(&got[..5], &aids[..5], "row {row}");
        assert_eq!(&got[5..], &turned, "row {row}");
    }
    // Features without clearance are refused by name before a batch.
    let e = shape
        .check(&without, "episode-7")
        .expect_err("no clearance");
    assert!(e.to_string().contains("episode-7"), "{e}");
    // A shape without clearance reads none.
    BatchShape::for_guidance_dims(5)
        .expect("width")
        .check(&without, "e")
        .expect("nothing to read");
}

#[test]
fn a_network_that_reads_clearance_flies_with_it_measured_at_every_state() {
    use forefly_agent::{EvalSet, FlightConfig, Views, fly};
    use forefly_model::{ForeFlyConfig, InstructionTokenizer};
    let device = DeviceChoice::Flex.device().expect("flex");
    device.seed(3);
    let config = ForeFlyConfig::tiny().with_guidance_dims(5 + CLEARANCE_DIMS);
    let model = config.init(&device).expect("tiny");
    let tokenizer = InstructionTokenizer::builtin().expect("tokenizer");
    let specs = EvalSet::all(1).specs().expect("specs");
    let mut cfg = FlightConfig::for_model(&model).expect("flight");
    assert!(cfg.shape.clearance);
    cfg.env.max_steps = 6;
    let flown = fly(&model, &tokenizer, &specs[..1], &cfg, &device, |_| ()).expect("fly");
    let f = &flown[0].features;
    assert!(f.steps() >= 1);
    for t in 0..f.steps() {
        let c = f.clearance(t).expect("measured at every state");
        assert!(c.iter().all(|v| (0.0..=1.0).contains(v)), "{c:?}");
    }
    // Blank views see nothing: every direction free at every state.
    cfg.views = Views::Blank;
    let blank = fly(&model, &tokenizer, &specs[..1], &cfg, &device, |_| ()).expect("fly");
    let f = &blank[0].features;
    for t in 0..f.steps() {
        assert_eq!(f.clearance(t), Some(&[1.0f32; CLEARANCE_VALUES][..]));
    }
}
