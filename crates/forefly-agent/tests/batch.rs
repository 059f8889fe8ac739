//! Batches from a demonstration: shapes, padding, exact targets and labels,
//! and no input reading a frame after `t`.

use burn::tensor::{Bool, Tensor};
use forefly_agent::{
    BatchShape, EpisodeFeatures, EpisodeView, GUIDANCE_DIMS, GuidanceConfig, guidance, make_batch,
};
use forefly_data::PoseRecord;
use forefly_data::{SampleConfig, build_samples};
use forefly_model::{DeviceChoice, TrajectoryEncoderConfig};

/// Token width of [`features`].
const D: usize = 4;

/// Every feature value encodes its frame: `1000 * (t + 1) + position`.
fn features(steps: usize) -> EpisodeFeatures {
    let per = 5 * 17 * D;
    let values = (0..steps * per)
        .map(|i| (1000 * (i / per + 1) + i % per) as f32)
        .collect();
    EpisodeFeatures::from_values(steps, D, values).expect("valid")
}

/// 40 m east in 3 m steps, then north: a turn, coverage anchors, a stop.
fn flight() -> Vec<PoseRecord> {
    let east = (0..14).map(|k| PoseRecord {
        position: [3.0 * k as f64, 0.0, 30.0],
        yaw_rad: 0.0,
    });
    let north = (1..12).map(|k| PoseRecord {
        position: [39.0, 3.0 * k as f64, 30.0],
        yaw_rad: std::f64::consts::FRAC_PI_2,
    });
    east.chain(north).collect()
}

/// The frame a value of [`features`] came from.
fn frame_of(v: f32) -> usize {
    (v as usize) / 1000 - 1
}

fn host<const N: usize>(t: Tensor<N>) -> Vec<f32> {
    t.into_data().convert::<f32>().try_to_vec().expect("f32")
}

fn mask(t: Tensor<2, Bool>) -> Vec<bool> {
    t.into_data().try_to_vec().expect("bool")
}

const TARGET: [f64; 3] = [40.0, 90.0, 1.0];

#[test]
fn batches_read_only_the_past_and_target_the_right_frames() {
    let device = DeviceChoice::Flex.device().expect("flex");
    let poses = flight();
    let samples = build_samples("e", &poses, &SampleConfig::default()).expect("samples");
    let feats = features(poses.len());
    let positions: Vec<[f64; 3]> = poses.iter().map(|p| p.position).collect();
    let yaws: Vec<f64> = poses.iter().map(|p| p.yaw_rad).collect();
    let tokens = [5u32, 6, 7];
    let ep = EpisodeView {
        tokens: &tokens,
        positions: &positions,
        yaws: &yaws,
        target: TARGET,
        features: &feats,
        phrase: None,
    };
    let traj = TrajectoryEncoderConfig::new(D)
        .with_max_points(8)
        .init(&device);
    let shape = BatchShape {
        recent: 5,
        max_instruction: 2,
        pad_id: 0,
        guidance: Some(GuidanceConfig::default()),
        clearance: false,
        phrase: None,
    };
    let last = samples.len() - 1;
    let picks = [0, 7, 20, last];
    let items: Vec<_> = picks.iter().map(|&i| (ep, &samples[i])).collect();
    let batch = make_batch(&items, &traj, shape, &device);
    let b = picks.len();
    let a_max = picks
        .iter()
        .map(|&i| samples[i].route.len())
        .max()
        .unwrap_or(0)
        .max(1);

    assert_eq!(batch.input.instruction.dims(), [b, 2]);
    assert!(mask(batch.input.instruction_pad.clone()).iter().all(|p| !p));
    assert_eq!(batch.input.trajectory.dims(), [b, 8, 3]);
    assert_eq!(batch.input.views.dims(), [b, 85, D]);
    assert_eq!(batch.input.recent.dims(), [b, 5 * 17, D]);
    assert_eq!(batch.input.route.dims(), [b, a_max, D]);
    assert_eq!(batch.target_proximal.dims(), [b, 17, D]);

    // Guidance: the vector of each sample's own state, from the start.
    let g = batch.input.guidance.clone().expect("guidance asked for");
    assert_eq!(g.dims(), [b, GUIDANCE_DIMS]);
    let g = host(g);
    for (row, &i) in picks.iter().enumerate() {
        let t = samples[i].t;
        let want = guidance(
            positions[0],
            TARGET,
            positions[t],
            yaws[t],
            &GuidanceConfig::default(),
        );
        assert_eq!(&g[row * GUIDANCE_DIMS..(row + 1) * GUIDANCE_DIMS], &want);
    }

    let views = host(batch.input.views);
    let recent = host(batch.input.recent);
    let recent_pad = mask(batch.input.recent_pad);
    let route = host(batch.input.route);
    let route_pad = mask(batch.input.route_pad);
    let tp = host(batch.target_proximal);
    let tc = host(batch.target_route);
    let has = host(batch.has_targets);
    let mag = host(batch.magnitude);
    for (row, &i) in picks.iter().enumerate() {
        let s = &samples[i];
        // Current views: exactly frame t.
        let v = &views[row * 85 * D..(row + 1) * 85 * D];
        assert_eq!(v, feats.frame(s.t));
        // Recent memory: front views of M_t^p in order, never after t, padded after.
        let r = &recent[row * 85 * D..(row + 1) * 85 * D];
        let kept = &s.recent[s.recent.len().saturating_sub(5)..];
        for (k, &f) in kept.iter().enumerate() {
            assert!(f <= s.t);
            assert_eq!(&r[k * 17 * D..(k + 1) * 17 * D], feats.view(f, 0));
        }
        let rp = &recent_pad[row * 85..(row + 1) * 85];
        assert_eq!(rp.iter().filter(|p| !**p).count(), kept.len() * 17);
        // Route memory: the global tokens of A_t, never after t.
        for (k, &f) in s.route.iter().enumerate() {
            assert!(f <= s.t);
            assert_eq!(
                &route[(row * a_max + k) * D..(row * a_max + k + 1) * D],
                feats.global(f)
            );
        }
        let ap = &route_pad[row * a_max..(row + 1) * a_max];
        assert_eq!(ap.iter().filter(|p| !**p).count(), s.route.len());
        // Targets: t + 1 and a_t^+, front view.
        let p = &tp[row * 17 * D..(row + 1) * 17 * D];
        let c = &tc[row * 17 * D..(row + 1) * 17 * D];
        match (s.proximal_target, s.route_target) {
            (Some(fp), Some(fc)) => {
                assert_eq!(fp, s.t + 1);
                assert_eq!(p, feats.view(fp, 0));
                assert_eq!(c, feats.view(fc, 0));
                assert_eq!(frame_of(c[0]), s.t + s.kappa.expect("kappa"));
                assert_eq!(has[row], 1.0);
            }
            _ => {
                assert_eq!(i, last);
                assert!(p.iter().chain(c).all(|&x| x == 0.0));
                assert_eq!(has[row], 0.0);
                assert_eq!(mag[row], 0.0);
            }
        }
    }
    // The first sample has no past: all of its trajectory is padding.
    let tpad = mask(batch.input.trajectory_pad);
    assert!(tpad[..8].iter().all(|&p| p));
    // At t = 7 the last 7 slots hold p_0..p_6 in the target-aligned start
    // frame (x from the start towards TARGET): p_0 - p_7 = (-21, 0, 0) world.
    assert!(tpad[8..9].iter().all(|&p| p) && tpad[9..16].iter().all(|&p| !p));
    let tr = host(batch.input.trajectory);
    let scale = 50.0f32; // TrajectoryEncoderConfig's default scale_m
    let bearing = TARGET[1].atan2(TARGET[0]);
    let (sb, cb) = bearing.sin_cos();
    assert!((f64::from(tr[(8 + 1) * 3] * scale) - (-21.0 * cb)).abs() < 1e-4);
    assert!((f64::from(tr[(8 + 1) * 3 + 1] * scale) - (21.0 * sb)).abs() < 1e-4);
    // Straight moves of 3 m, labelled in the same frame: world +x at the
    // first sample, world +y after the corner (t = 20, yaw 90 degrees).
    assert!((mag[0] - 3.0).abs() < 1e-6);
    let dir = host(batch.direction);
    for (row, world) in [(0, [1.0, 0.0]), (2, [0.0, 1.0])] {
        let want = [
            cb * world[0] + sb * world[1],
            -sb * world[0] + cb * world[1],
            0.0,
        ];
        let d = [0, 1, 2].map(|k| f64::from(dir[3 * row + k]));
        for (got, want) in d.iter().zip(want) {
            assert!((got - want).abs() < 1e-6, "{row}: {d:?} vs {want:?}");
        }
        // And back to the body frame the kinematics take.
        let s = &samples[picks[row]];
        let body = shape.frame_to_body(&ep, s.t, d);
        for (got, want) in body.iter().zip(s.action.direction) {
            assert!((got - want).abs() < 1e-6, "{row}: {body:?}");
        }
    }
}

#[test]
fn without_guidance_history_and_labels_stay_in_the_body_frame() {
    let device = DeviceChoice::Flex.device().expect("flex");
    let poses = flight();
    let samples = build_samples("e", &poses, &SampleConfig::default()).expect("samples");
    let feats = features(poses.len());
    let positions: Vec<[f64; 3]> = poses.iter().map(|p| p.position).collect();
    let yaws: Vec<f64> = poses.iter().map(|p| p.yaw_rad).collect();
    let ep = EpisodeView {
        tokens: &[5],
        positions: &positions,
        yaws: &yaws,
        target: TARGET,
        features: &feats,
        phrase: None,
    };
    let traj = TrajectoryEncoderConfig::new(D)
        .with_max_points(8)
        .init(&device);
    let shape = BatchShape::for_guidance_dims(0).expect("no guidance");
    let batch = make_batch(
        &[(ep, &samples[7]), (ep, &samples[20])],
        &traj,
        shape,
        &device,
    );
    let tr = host(batch.input.trajectory);
    assert!((tr[3] * 50.0 - (-21.0)).abs() < 1e-4 && tr[4].abs() < 1e-6);
    // Body frame: both straight moves are "forward".
    let dir = host(batch.direction);
    for (got, want) in dir.iter().zip([1.0, 0.0, 0.0, 1.0, 0.0, 0.0]) {
        assert!((got - want).abs() < 1e-6, "{dir:?}");
    }
}

#[test]
fn phrase_labels_are_one_hot_where_known_and_zero_where_not() {
    let device = DeviceChoice::Flex.device().expect("flex");
    let poses = flight();
    let samples = build_samples("e", &poses, &SampleConfig::default()).expect("samples");
    let feats = features(poses.len());
    let positions: Vec<[f64; 3]> = poses.iter().map(|p| p.position).collect();
    let yaws: Vec<f64> = poses.iter().map(|p| p.yaw_rad).collect();
    let tokens = [5u32, 6, 7];
    let known = EpisodeView {
        tokens: &tokens,
        positions: &positions,
        yaws: &yaws,
        target: TARGET,
        features: &feats,
        phrase: Some(forefly_agent::TargetPhrase {
            class: 2,
            colour: 1,
        }),
    };
    let unknown = EpisodeView {
        phrase: None,
        ..known
    };
    let traj = TrajectoryEncoderConfig::new(D)
        .with_max_points(8)
        .init(&device);
    let shape = BatchShape {
        recent: 5,
        max_instruction: 4,
        pad_id: 0,
        guidance: None,
        clearance: false,
        phrase: Some([3, 2]),
    };
    let items = [(known, &samples[0]), (unknown, &samples[3])];
    let batch = make_batch(&items, &traj, shape, &device);
    assert_eq!(
        host(batch.target_class.expect("labels")),
        vec![0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
    );
    assert_eq!(
        host(batch.target_colour.expect("labels")),
        vec![0.0, 1.0, 0.0, 0.0]
    );
    // A network without the head gets no phrase labels.
    let none = make_batch(
        &items,
        &traj,
        BatchShape {
            clearance: false,
            phrase: None,
            ..shape
        },
        &device,
    );
    assert!(none.target_class.is_none() && none.target_colour.is_none());
}
