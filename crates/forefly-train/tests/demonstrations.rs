//! Rendered expert demonstrations: replaying their labels in the simulator
//! retraces the route, and a written dataset reads back.

use forefly_data::{SampleConfig, build_samples, read_dataset};
use forefly_metrics::{Protocol, Split};
use forefly_sim::{Action, CameraConfig, Env, EnvConfig, Purpose, Renderer, SimEnv, WorldCache};
use forefly_train::{DemonstrationSet, Silent, demonstration, write_dataset};
use nalgebra::Vector3;

#[test]
fn replaying_the_labels_in_the_simulator_reproduces_the_route() {
    let (world, spec) = WorldCache::default()
        .episode(Split::Seen, Purpose::Train, 2)
        .expect("episode");
    let renderer = Renderer::new(CameraConfig::default()).expect("valid");
    let demo = demonstration(&world, &spec, &renderer);
    let samples =
        build_samples(&demo.meta.id, &demo.meta.poses, &SampleConfig::default()).expect("samples");
    let mut env = SimEnv::new(EnvConfig {
        render: false,
        ..EnvConfig::default()
    })
    .expect("valid");
    env.reset(&spec).expect("reset");
    for s in &samples {
        let d = s.action.direction;
        let t = env
            .step(&Action {
                direction: Vector3::new(d[0], d[1], d[2]),
                magnitude_m: s.action.magnitude_m,
            })
            .expect("step");
        let want = demo.meta.poses[(s.t + 1).min(samples.len() - 1)].position;
        let got = t.observation.pose.position;
        assert!(
            (got - nalgebra::Point3::from(want)).norm() < 1e-6,
            "step {}: {got:?} vs {want:?}",
            s.t
        );
        // The simulator turns the UAV as the demonstration's poses do, up to
        // the last bit (the heading of the step taken from its direction and
        // length against the heading of the positions' difference).
        let yaw = demo.meta.poses[(s.t + 1).min(samples.len() - 1)].yaw_rad;
        if !t.done {
            let err = (t.observation.pose.yaw_rad - yaw).abs();
            assert!(err < 1e-12, "step {}: yaw off by {err}", s.t);
        }
        assert_eq!(t.done, s.is_terminal(), "step {}", s.t);
    }
    let record = env.record().expect("record");
    let outcome = Protocol::default().evaluate(&record).expect("valid");
    assert!(outcome.success, "the demonstration succeeds when replayed");
}

#[test]
fn generated_datasets_read_back() {
    let out = std::env::temp_dir().join(format!("forefly-gen-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let set = DemonstrationSet {
        splits: vec![Split::UnseenObject],
        purpose: Purpose::Eval,
        per_split: 2,
        first: 0,
        view_px: 16,
        threads: 2,
    };
    let ids = write_dataset(&out, &set, &Silent).expect("generate");
    let data = read_dataset(&out).expect("read back");
    assert_eq!(
        data.iter().map(|e| e.meta.id.clone()).collect::<Vec<_>>(),
        ids
    );
    for e in &data {
        assert_eq!((e.meta.width, e.meta.height), (16, 16));
        assert!(e.frames.depth.is_some() && e.frames.semantic.is_some());
        assert_eq!(e.split(), Split::UnseenObject);
    }
    std::fs::remove_dir_all(&out).expect("clean");
}
