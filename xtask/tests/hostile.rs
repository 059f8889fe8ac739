//! Issue 14's hostile inputs, each run as a user would under a 4 GB
//! address-space limit (`ulimit -v 4000000`) with a deadline: a typed error
//! and exit 1 (or a correct result), never a panic (101), an abort (134),
//! a hang, or exit 0 with a wrong result.

mod common;

use std::path::Path;

use common::{fifo, limited, refused, s, scratch};
use forefly_testkit::files::{Scratch, copy_tree};
use serde_json::{Value, json};

const LLAMA: &str = "../crates/forefly-model/tests/fixtures/llama-tiny";

/// A copy of the tiny Llama fixture with `edit` applied to its config.json.
fn llama_with(name: &str, edit: impl FnOnce(&mut Value)) -> Scratch {
    let dir = scratch(&format!("llama-{name}"));
    for f in ["config.json", "model.safetensors"] {
        std::fs::copy(
            Path::new(env!("CARGO_MANIFEST_DIR")).join(LLAMA).join(f),
            dir.join(f),
        )
        .expect("copy fixture");
    }
    let path = dir.join("config.json");
    let mut v: Value =
        serde_json::from_str(&std::fs::read_to_string(&path).expect("read")).expect("json");
    edit(&mut v);
    std::fs::write(&path, v.to_string()).expect("write");
    dir
}

#[test]
fn huge_llama_configs_are_refused_before_allocating() {
    for (key, value, needle) in [
        (
            "num_hidden_layers",
            json!(1_000_000_000u64),
            "`num_hidden_layers`: 1000000000 exceeds the bound of 1024",
        ),
        (
            "max_position_embeddings",
            json!(100_000_000_000u64),
            "`max_position_embeddings`",
        ),
        ("vocab_size", json!(1u64 << 40), "`vocab_size`"),
        (
            "tie_word_embeddings",
            json!("yes"),
            "`tie_word_embeddings`: not true or false",
        ),
    ] {
        let dir = llama_with(key, |v| v[key] = value);
        refused(
            &["llm-logits", "--model", s(&dir), "--tokens", "1,2"],
            &[needle, "config.json"],
        );
    }
    // Every field within its bound, the whole too large for the budget.
    let dir = llama_with("budget", |v| {
        v["hidden_size"] = json!(16384);
        v["intermediate_size"] = json!(65536);
        v["num_hidden_layers"] = json!(64);
        v["head_dim"] = json!(128);
    });
    refused(
        &["llm-logits", "--model", s(&dir), "--tokens", "1"],
        &["cannot be built on this machine"],
    );
    // A FIFO where the weights should be: refused, not waited on.
    let dir = llama_with("fifo", |_| {});
    std::fs::remove_file(dir.join("model.safetensors")).expect("rm");
    fifo(&dir.join("model.safetensors"));
    refused(
        &["llm-logits", "--model", s(&dir), "--tokens", "1"],
        &["model.safetensors", "not a regular file"],
    );
}

/// A checkpoint folder whose config.json is the tiny preset edited by
/// `edit`, and no weights (the config is refused first).
fn checkpoint_with(name: &str, edit: impl FnOnce(&mut Value)) -> Scratch {
    let dir = scratch(&format!("checkpoint-{name}"));
    let mut v = serde_json::to_value(forefly_model::ForeFlyConfig::tiny()).expect("json");
    edit(&mut v);
    std::fs::write(dir.join("config.json"), v.to_string()).expect("write");
    dir
}

#[test]
fn hostile_checkpoint_configs_are_typed_errors() {
    let paper = serde_json::to_value(forefly_model::ForeFlyConfig::paper()).expect("json");
    type Edit = Box<dyn FnOnce(&mut Value)>;
    let cases: Vec<(&str, Edit, &str)> = vec![
        (
            "layers",
            Box::new(|v| v["llm"]["n_layers"] = json!(1_000_000_000u64)),
            "`llm.n_layers`: 1000000000 exceeds the bound",
        ),
        (
            "seq",
            Box::new(|v| v["llm"]["max_seq_len"] = json!(100_000_000_000u64)),
            "`llm.max_seq_len`",
        ),
        (
            "points",
            Box::new(|v| v["trajectory_points"] = json!(1_000_000_000u64)),
            "`trajectory_points`",
        ),
        (
            "foresight",
            Box::new(|v| v["n_foresight"] = json!(1_000_000_000u64)),
            "`n_foresight`",
        ),
        (
            "paper",
            Box::new(move |v| *v = paper),
            "cannot be built on this machine",
        ),
        (
            "misspelt",
            Box::new(|v| v["llm"]["n_layerz"] = json!(2)),
            "`llm.n_layerz`: unknown field",
        ),
        (
            "tie",
            Box::new(|v| v["llm"]["tie_word_embeddings"] = json!("yes")),
            "invalid JSON",
        ),
    ];
    for (name, edit, needle) in cases {
        let dir = checkpoint_with(name, edit);
        refused(
            &[
                "eval",
                "--checkpoint",
                s(&dir),
                "--episodes",
                "1",
                "--split",
                "seen",
            ],
            &[needle, "config.json"],
        );
    }
    let dir = checkpoint_with("dup", |_| {});
    let text = std::fs::read_to_string(dir.join("config.json")).expect("read");
    let dup = text.replacen('{', "{\"n_foresight\": 3, ", 1);
    std::fs::write(dir.join("config.json"), dup).expect("write");
    refused(
        &["eval", "--checkpoint", s(&dir), "--episodes", "1"],
        &["duplicate key `n_foresight`"],
    );
    let dir = checkpoint_with("fifo", |_| {});
    fifo(&dir.join("model.safetensors"));
    refused(
        &["eval", "--checkpoint", s(&dir), "--episodes", "1"],
        &["model.safetensors", "not a regular file"],
    );
}

#[test]
fn memory_trace_streams_a_long_random_walk() {
    // 10,000 steps of a seeded random walk (it used to hold 3.9 GB).
    let mut state: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut next = || {
        state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1);
        (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let mut p = [0.0f64; 3];
    let mut positions = Vec::new();
    for _ in 0..10_000 {
        for c in &mut p {
            *c += 10.0 * next();
        }
        positions.push(json!(p));
    }
    let f = scratch("walk").within("walk.json");
    std::fs::write(&f, json!({ "positions": positions }).to_string()).expect("write");
    let r = limited(&["memory-trace", "--input", s(&f)]);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    assert!(
        r.stdout.starts_with("{\"steps\":[{\"t\":0,"),
        "{}",
        &r.stdout[..80]
    );
    assert!(r.stderr.contains("10000 steps"), "{}", r.stderr);
}

#[test]
fn sizes_and_special_files_are_bounded() {
    refused(
        &[
            "render",
            "--map-size",
            "100000",
            "--out",
            s(&scratch("render")),
        ],
        &["--map-size 100000 is out of range"],
    );
    refused(
        &[
            "train-tokenizer",
            "--vocab",
            "100000000",
            "--out",
            s(&scratch("tok").within("t.json")),
        ],
        &["--vocab 100000000 is out of range"],
    );
    // plot --size 40000: tests/cli.rs.
    refused(
        &["bench-metrics", "--episodes", "/dev/zero"],
        &["/dev/zero", "not a regular file"],
    );
    let pipe = scratch("pipe").within("episodes.jsonl");
    fifo(&pipe);
    refused(
        &["bench-metrics", "--episodes", s(&pipe)],
        &["not a regular file"],
    );
    refused(&["anchors", "--input", s(&pipe)], &["not a regular file"]);
    // 65 MiB (sparse) files: a trajectory past the document bound is refused
    // from its length; an episode line past it after reading the bound.
    let big = scratch("big").within("big.json");
    std::fs::File::create(&big)
        .and_then(|f| f.set_len(65 << 20))
        .expect("sparse file");
    refused(
        &["anchors", "--input", s(&big)],
        &["big.json", "exceed the bound of 67108864 bytes"],
    );
    refused(
        &["bench-metrics", "--episodes", s(&big)],
        &[
            "big.json",
            "line 1",
            "longer than the bound of 67108864 bytes",
        ],
    );
    let dup = scratch("dup").within("dup.json");
    std::fs::write(
        &dup,
        r#"{"positions": [[0, 0, 0]], "positions": [[1, 1, 1]]}"#,
    )
    .expect("write");
    refused(
        &["anchors", "--input", s(&dup)],
        &["dup.json", "duplicate key `positions`"],
    );
}

#[test]
fn errors_name_the_path() {
    let file = scratch("plot-out").within("a-file");
    std::fs::write(&file, b"x").expect("write");
    refused(
        &[
            "plot",
            "--episodes",
            "../datasets/examples/episodes.jsonl",
            "--out",
            s(&file),
        ],
        &["a-file is a file"],
    );
    // Finite coordinates whose distances overflow f64.
    let good = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../datasets/examples/episodes.jsonl"),
    )
    .expect("example");
    let mut ep: Value = serde_json::from_str(good.lines().next().expect("line")).expect("json");
    ep["path"] = json!([[0, 0, 0], [1e308, 0, 0], [-1e308, 0, 0]]);
    let f = scratch("overflow").within("overflow.jsonl");
    std::fs::write(&f, format!("{ep}\n")).expect("write");
    refused(
        &["bench-metrics", "--episodes", s(&f)],
        &["overflow.jsonl, line 1", "path length overflows"],
    );
    refused(
        &["gen-data", "--out", "/proc/forefly-x", "--episodes", "1"],
        &["/proc/forefly-x", "cannot create this folder"],
    );
}

/// A PNG that is only a header declaring `w x h` RGB pixels (and a token
/// IDAT chunk), as a hostile file would be.
fn png_header(w: u32, h: u32) -> Vec<u8> {
    fn crc(bytes: &[u8]) -> u32 {
        let mut c = 0xFFFF_FFFFu32;
        for &b in bytes {
            c ^= u32::from(b);
            for _ in 0..8 {
                c = if c & 1 == 1 {
                    0xEDB8_8320 ^ (c >> 1)
                } else {
                    c >> 1
                };
            }
        }
        !c
    }
    let chunk = |kind: &[u8; 4], data: &[u8]| {
        let mut body = kind.to_vec();
        body.extend_from_slice(data);
        let mut out = (data.len() as u32).to_be_bytes().to_vec();
        out.extend_from_slice(&body);
        out.extend_from_slice(&crc(&body).to_be_bytes());
        out
    };
    let mut ihdr = w.to_be_bytes().to_vec();
    ihdr.extend_from_slice(&h.to_be_bytes());
    ihdr.extend_from_slice(&[8, 2, 0, 0, 0]);
    let mut png = b"\x89PNG\r\n\x1a\n".to_vec();
    png.extend(chunk(b"IHDR", &ihdr));
    png.extend(chunk(
        b"IDAT",
        &[0x78, 0x9c, 0x03, 0x00, 0x00, 0x00, 0x00, 0x01],
    ));
    png.extend(chunk(b"IEND", &[]));
    png
}

#[test]
fn validate_passes_good_data_and_reports_each_defect() {
    let fixture = Path::new(env!("CARGO_MANIFEST_DIR")).join("../datasets/traveluav-fixture");
    let r = limited(&["validate", "--data", s(&fixture)]);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let v: Value = serde_json::from_str(&r.stdout).expect("summary JSON");
    assert_eq!(
        (
            v["layout"].as_str(),
            v["episodes"].as_u64(),
            v["frames"].as_u64()
        ),
        (Some("traveluav"), Some(1), Some(3))
    );
    assert_eq!(v["splits"]["unseen_map"], json!(1));

    // TravelUAV: a 60-byte header declaring 1e6 x 1e6 pixels, and one of
    // 8000 x 8000, are refused from their headers.
    let bad = scratch("traveluav-bad");
    copy_tree(&fixture, &bad);
    let traj = bad.join("ModularPark/traj_0001");
    let second = bad.join("ModularPark/traj_0002");
    copy_tree(&traj, &second);
    std::fs::write(
        traj.join("leftcamera/000001.png"),
        png_header(1_000_000, 1_000_000),
    )
    .expect("write");
    std::fs::write(second.join("rearcamera/000002.png"), png_header(8000, 8000)).expect("write");
    let r = limited(&["validate", "--data", s(&bad)]);
    assert_eq!(r.code, Some(1), "{}", r.stderr);
    for needle in [
        "1000000x1000000 pixels exceed the bound of 4096",
        "8000x8000 pixels",
        "2 problem(s)",
    ] {
        assert!(r.stderr.contains(needle), "{:?} lacks {needle:?}", r.stderr);
    }

    // gen-data output passes; then three defects, each reported.
    let data = scratch("gen").within("data");
    let r = limited(&["gen-data", "--out", s(&data), "--episodes", "2"]);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let r = limited(&["validate", "--data", s(&data)]);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let v: Value = serde_json::from_str(&r.stdout).expect("summary JSON");
    assert_eq!(
        (
            v["layout"].as_str(),
            v["episodes"].as_u64(),
            v["problems"].as_u64()
        ),
        (Some("episodes"), Some(2), Some(0))
    );
    let eps = data.join("episodes");
    let mut ids: Vec<String> = std::fs::read_dir(&eps)
        .expect("list")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    ids.sort();
    let frames = eps.join(&ids[0]).join("frames.safetensors");
    let len = std::fs::metadata(&frames).expect("meta").len();
    let f = std::fs::OpenOptions::new()
        .write(true)
        .open(&frames)
        .expect("open");
    f.set_len(len / 2).expect("truncate");
    let meta = eps.join(&ids[1]).join("episode.json");
    let mut m: Value =
        serde_json::from_str(&std::fs::read_to_string(&meta).expect("read")).expect("json");
    m["poses"][3]["position"][1] = json!("x");
    std::fs::write(&meta, m.to_string()).expect("write");
    std::fs::create_dir_all(eps.join("stray")).expect("dir");
    let r = limited(&["validate", "--data", s(&data)]);
    assert_eq!(r.code, Some(1), "{}", r.stderr);
    for needle in [
        "frames.safetensors",
        "`poses[3].position[1]`",
        "stray: an episode folder that manifest.json does not list",
        "3 problem(s)",
    ] {
        assert!(r.stderr.contains(needle), "{:?} lacks {needle:?}", r.stderr);
    }
}
