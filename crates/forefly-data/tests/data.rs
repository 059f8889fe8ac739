//! Episodes round-trip, TravelUAV fixtures read, bad inputs are typed errors,
//! and samples never leak targets into inputs.

use forefly_testkit::files::Scratch;
use std::path::{Path, PathBuf};

use forefly_data::{
    CAMERA_FOLDERS, DataError, EPISODE_FORMAT, EpisodeData, EpisodeMeta, Frames, MapRecord,
    PoseRecord, SampleConfig, TargetRecord, build_samples, read_dataset, read_episode,
    read_traveluav, write_episode, write_manifest,
};
use forefly_metrics::Split;
use proptest::prelude::*;
use serde_json::json;

fn temp(name: &str) -> Scratch {
    Scratch::dir(&format!("data-{name}"))
}

fn episode(t: usize, w: usize, h: usize) -> EpisodeData {
    let poses = (0..t)
        .map(|i| PoseRecord {
            position: [i as f64 * 5.0, 0.0, 30.0],
            yaw_rad: 0.0,
        })
        .collect();
    let n = t * 5 * w * h;
    EpisodeData {
        meta: EpisodeMeta {
            format: EPISODE_FORMAT.into(),
            id: "ep-1".into(),
            split: "unseen_map".into(),
            map: MapRecord {
                name: "builtin-1000".into(),
                seed: Some(1000),
            },
            instruction: "Take off and find the red car.".into(),
            target: TargetRecord {
                position: [20.0, 0.0, 1.0],
                description: "red car".into(),
                category: "car".into(),
            },
            poses,
            width: w,
            height: h,
        },
        frames: Frames {
            steps: t,
            height: h,
            width: w,
            rgb: (0..3 * n).map(|i| (i % 251) as u8).collect(),
            depth: Some(vec![7; n]),
            semantic: None,
        },
    }
}

#[test]
fn episodes_and_datasets_round_trip() {
    let dir = temp("roundtrip");
    let ep = episode(4, 3, 2);
    write_episode(&dir.join("episodes/ep-1"), &ep).expect("write");
    write_manifest(&dir, &["ep-1".to_owned()]).expect("manifest");
    let back = read_dataset(&dir).expect("read");
    assert_eq!(back, vec![ep.clone()]);
    assert_eq!(back[0].split(), Split::UnseenMap);
    assert_eq!(
        back[0].frames.rgb_view(1, 2),
        &ep.frames.rgb[(5 + 2) * 18..(5 + 3) * 18]
    );
}

#[test]
fn an_episode_whose_id_differs_from_its_folder_is_refused() {
    let dir = temp("id-mismatch");
    write_episode(&dir.join("episodes/ep-2"), &episode(2, 2, 2)).expect("write");
    write_manifest(&dir, &["ep-2".to_owned()]).expect("manifest");
    expect_field(read_dataset(&dir).expect_err("id differs"), "id");
    let data = forefly_data::Dataset::open(&dir).expect("open");
    expect_field(data.read(0).expect_err("id differs"), "id");
}

fn expect_field(err: DataError, want: &str) {
    match err {
        DataError::Field { field, .. } => assert_eq!(field, want),
        other => panic!("expected a Field error on {want}, got {other}"),
    }
}

#[test]
fn bad_episodes_are_typed_errors() {
    let dir = temp("bad");
    let ep = episode(3, 2, 2);
    let d = dir.join("e");
    write_episode(&d, &ep).expect("write");
    let meta_path = d.join("episode.json");
    let original = std::fs::read_to_string(&meta_path).expect("read");
    let edit = |f: &dyn Fn(&mut serde_json::Value)| {
        let mut v: serde_json::Value = serde_json::from_str(&original).expect("json");
        f(&mut v);
        std::fs::write(&meta_path, v.to_string()).expect("write");
        read_episode(&d).expect_err("must fail")
    };
    expect_field(
        edit(&|v| v["poses"][1]["position"][2] = json!(null)),
        "poses[1].position[2]",
    );
    expect_field(
        edit(&|v| v["target"]["position"] = json!([1, 2])),
        "target.position",
    );
    assert!(
        matches!(edit(&|v| v["split"] = json!("train")), DataError::UnknownSplit { value, .. } if value == "train")
    );
    assert!(matches!(
        edit(&|v| v["poses"] = json!([])),
        DataError::EmptyTrajectory { .. }
    ));
    assert!(matches!(
        edit(&|v| v["width"] = json!(3)),
        DataError::Tensor { .. }
    ));
    std::fs::write(&meta_path, "{ not json").expect("write");
    assert!(matches!(read_episode(&d), Err(DataError::Json { .. })));
    std::fs::write(&meta_path, &original).expect("write");
    std::fs::write(d.join("frames.safetensors"), b"garbage").expect("write");
    assert!(matches!(read_episode(&d), Err(DataError::Tensor { .. })));
    std::fs::remove_file(d.join("frames.safetensors")).expect("rm");
    assert!(
        matches!(read_episode(&d), Err(DataError::Missing { path }) if path.ends_with("frames.safetensors"))
    );
    // Writing validates too.
    let mut nan = episode(2, 2, 2);
    nan.meta.poses[1].position[0] = f64::NAN;
    expect_field(
        write_episode(&dir.join("nan"), &nan).expect_err("must fail"),
        "poses[1].position[0]",
    );
}

fn write_png(path: &Path, w: u32, h: u32, rgb: &[u8]) {
    let f = std::fs::File::create(path).expect("create");
    let mut e = png::Encoder::new(std::io::BufWriter::new(f), w, h);
    e.set_color(png::ColorType::Rgb);
    e.set_depth(png::BitDepth::Eight);
    e.write_header()
        .expect("header")
        .write_image_data(rgb)
        .expect("data");
}

/// A TravelUAV trajectory folder with `t` frames of `w x h` images.
fn traveluav_fixture(root: &Path, t: usize, w: u32, h: u32) -> PathBuf {
    let dir = root.join("ModularPark").join("traj_0001");
    std::fs::create_dir_all(&dir).expect("dir");
    let states: Vec<_> = (0..t)
        .map(|i| {
            // NED: north 10 m per step, 20 m up (z = -20), yaw 90 deg east (qz = sin 45).
            let s = std::f64::consts::FRAC_1_SQRT_2;
            json!({"position": [10.0 * i as f64, 0.0, -20.0], "orientation": [0.0, 0.0, s, s]})
        })
        .collect();
    let merged = json!({
        "trajectory": [[0.0, 0.0, 0.0, 0.0, 0.0, 0.0]],
        "trajectory_raw": states,
        "conversations": [{"from": "human", "value": "Fly north and find the white truck. "}, {"from": "gpt", "value": "ok"}],
    });
    std::fs::write(dir.join("merged_data.json"), merged.to_string()).expect("write");
    std::fs::write(
        dir.join("mark.json"),
        json!({"object_name": "white truck", "target": {"position": [30.0, 5.0, -1.0]}})
            .to_string(),
    )
    .expect("write");
    for (v, folder) in CAMERA_FOLDERS.iter().enumerate() {
        std::fs::create_dir_all(dir.join(folder)).expect("dir");
        for i in 0..t {
            let px: Vec<u8> = (0..w * h)
                .flat_map(|_| [v as u8 * 40, i as u8 * 10, 200])
                .collect();
            write_png(&dir.join(folder).join(format!("{i:06}.png")), w, h, &px);
        }
    }
    dir
}

#[test]
fn traveluav_fixture_converts_ned_and_round_trips() {
    let root = temp("traveluav");
    let dir = traveluav_fixture(&root, 3, 4, 3);
    let ep = read_traveluav(&dir, Split::UnseenMap).expect("read");
    assert_eq!(ep.meta.id, "traj_0001");
    assert_eq!(ep.meta.map.name, "ModularPark");
    assert_eq!(ep.meta.instruction, "Fly north and find the white truck.");
    assert_eq!(ep.meta.poses[2].position, [20.0, 0.0, 20.0], "z up");
    // NED yaw +90 deg (east) is -90 deg in the z-up frame (x north, y west).
    assert!((ep.meta.poses[0].yaw_rad + std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    assert_eq!(ep.meta.target.position, [30.0, -5.0, 1.0]);
    assert_eq!((ep.meta.width, ep.meta.height), (4, 3));
    // View order front, rear, left, right, down: the red channel encodes the folder.
    assert_eq!(ep.frames.rgb_view(1, 3)[..3], [120, 10, 200]);
    let out = root.join("converted");
    write_episode(&out, &ep).expect("write");
    assert_eq!(read_episode(&out).expect("read"), ep);
}

#[test]
fn traveluav_bad_inputs_are_typed_errors() {
    let root = temp("traveluav-bad");
    let dir = traveluav_fixture(&root, 3, 4, 3);
    std::fs::remove_file(dir.join("leftcamera/000001.png")).expect("rm");
    assert!(
        matches!(read_traveluav(&dir, Split::Seen), Err(DataError::FrameCount { expected: 3, got: 2, path }) if path.ends_with("leftcamera"))
    );
    write_png(&dir.join("leftcamera/000001.png"), 5, 3, &[0; 45]);
    assert!(
        matches!(read_traveluav(&dir, Split::Seen), Err(DataError::Image { path, .. }) if path.ends_with("leftcamera/000001.png"))
    );
    write_png(&dir.join("leftcamera/000001.png"), 4, 3, &[0; 36]);
    assert!(read_traveluav(&dir, Split::Seen).is_ok());
    std::fs::write(dir.join("leftcamera/000001.png"), b"not a png").expect("write");
    assert!(matches!(
        read_traveluav(&dir, Split::Seen),
        Err(DataError::Image { .. })
    ));
    write_png(&dir.join("leftcamera/000001.png"), 4, 3, &[0; 36]);

    let merged_path = dir.join("merged_data.json");
    let merged: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&merged_path).expect("read")).expect("json");
    let mut bad = merged.clone();
    bad["trajectory_raw"][2]["position"][1] = json!("nan");
    std::fs::write(&merged_path, bad.to_string()).expect("write");
    expect_field(
        read_traveluav(&dir, Split::Seen).expect_err("nan"),
        "trajectory_raw[2].position[1]",
    );
    // A zero quaternion has no yaw (it used to read as 0).
    let mut bad = merged.clone();
    bad["trajectory_raw"][1]["orientation"] = json!([0.0, 0.0, 0.0, 0.0]);
    std::fs::write(&merged_path, bad.to_string()).expect("write");
    expect_field(
        read_traveluav(&dir, Split::Seen).expect_err("zero quaternion"),
        "trajectory_raw[1].orientation",
    );
    // Without a human turn there is no instruction (a gpt reply is not one).
    let mut bad = merged.clone();
    bad["conversations"] = json!([{"from": "gpt", "value": "Sure, flying now."}]);
    std::fs::write(&merged_path, bad.to_string()).expect("write");
    expect_field(
        read_traveluav(&dir, Split::Seen).expect_err("no human turn"),
        "conversations",
    );
    let mut bad = merged.clone();
    bad["trajectory_raw"] = json!([]);
    std::fs::write(&merged_path, bad.to_string()).expect("write");
    assert!(matches!(
        read_traveluav(&dir, Split::Seen),
        Err(DataError::EmptyTrajectory { .. })
    ));
    std::fs::write(&merged_path, merged.to_string()).expect("write");
    std::fs::remove_file(dir.join("mark.json")).expect("rm");
    assert!(
        matches!(read_traveluav(&dir, Split::Seen), Err(DataError::Missing { path }) if path.ends_with("mark.json"))
    );
}

#[test]
fn the_shipped_traveluav_fixture_reads() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../datasets/traveluav-fixture/ModularPark/traj_0001");
    let ep = read_traveluav(&dir, Split::UnseenMap).expect("shipped fixture");
    assert_eq!(ep.len(), 3);
    assert_eq!(
        ep.meta.instruction,
        "Fly north along the road and find the white truck next to the bridge."
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn samples_never_leak_targets_into_inputs(steps in prop::collection::vec((0usize..3, -20i32..=20, -3.2f64..3.2), 0..80), recent in 1usize..7) {
        let mut p = [0.0, 0.0, 10.0];
        let mut poses = vec![PoseRecord { position: p, yaw_rad: 0.0 }];
        for (axis, n, yaw) in steps {
            p[axis] += f64::from(n);
            poses.push(PoseRecord { position: p, yaw_rad: yaw });
        }
        let cfg = SampleConfig { memory: forefly_memory::MemoryConfig { recent_frames: recent, ..Default::default() } };
        let samples = build_samples("prop", &poses, &cfg).expect("valid");
        prop_assert_eq!(samples.len(), poses.len());
        for s in &samples {
            prop_assert!(s.input_frames().all(|i| i <= s.t));
            prop_assert!(s.target_frames().all(|i| i > s.t));
            prop_assert!(s.recent.len() <= recent && s.recent.last() == Some(&s.t));
            if s.is_terminal() {
                prop_assert_eq!(s.t, poses.len() - 1);
                prop_assert_eq!(s.action.magnitude_m, 0.0);
                prop_assert!(s.route_target.is_none());
            } else {
                prop_assert_eq!(s.proximal_target, Some(s.t + 1));
                prop_assert_eq!(s.kappa, s.route_target.map(|a| a - s.t));
            }
        }
    }
}
