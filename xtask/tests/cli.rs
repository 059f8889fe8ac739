//! The commands as a user runs them: stdout carries only the result, errors
//! name the file and the field or line.

mod common;

use forefly_testkit::files::Scratch;
use std::process::{Command, Output};

use common::{refused, s};
use forefly_testkit::{reference, trajectories};
use serde_json::{Value, json};

fn xtask(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_xtask"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("xtask runs")
}

fn stdout_json(out: &Output) -> Value {
    assert!(
        out.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("stdout is exactly one JSON value")
}

/// A scratch file holding `contents`, removed with its folder on drop.
fn temp_file(name: &str, contents: &str) -> Scratch {
    let path = Scratch::dir("xtask-file").within(name);
    std::fs::write(&path, contents).expect("write");
    path
}

const EXAMPLE: &str = "../datasets/examples/city_flight.json";

#[test]
fn anchors_of_the_shipped_example() {
    let v = stdout_json(&xtask(&["anchors", "--input", EXAMPLE]));
    assert_eq!(v["turns"], json!([3, 23]));
    assert_eq!(v["events"], json!([0, 3, 23, 56]));
    assert_eq!(v["coverage"], json!([8, 13, 18, 29, 35, 41, 50, 55]));
    assert_eq!(
        v["anchors"],
        json!([0, 3, 8, 13, 18, 23, 29, 35, 41, 50, 55, 56])
    );
    let next = v["next_anchor"].as_array().expect("list");
    assert_eq!(next.len(), 57);
    assert_eq!(next[0], json!(3));
    assert_eq!(next[56], Value::Null);
    assert_eq!(v["kappa"][41], json!(9));
    assert_eq!(v["kappa"][56], Value::Null);
}

#[test]
fn anchors_and_memory_trace_agree_with_the_reference() {
    for (seed, p) in [
        (0, trajectories::grid_walk(11, 120, 9, 0.3)),
        (1, trajectories::smooth_flight(5, 120, 8.0)),
    ] {
        let text = json!({ "positions": p.iter().map(|q| [q.x, q.y, q.z]).collect::<Vec<_>>() });
        let f = temp_file(&format!("traj{seed}.json"), &text.to_string());
        let f = f.to_str().expect("utf-8 path");
        let args = ["--turn-threshold-deg", "25", "--coverage-spacing", "17"];
        let mut a = vec!["anchors", "--input", f];
        a.extend(args);
        let v = stdout_json(&xtask(&a));
        let (turns, events, anchors) = reference::offline(&p, 25.0, 17.0, 0.0);
        assert_eq!(v["turns"], json!(turns));
        assert_eq!(v["events"], json!(events));
        assert_eq!(v["anchors"], json!(anchors));
        assert_eq!(v["kappa"], json!(reference::kappas(&anchors, p.len())));

        let mut a = vec!["memory-trace", "--input", f, "--recent", "3"];
        a.extend(args);
        let v = stdout_json(&xtask(&a));
        let online = reference::online(&p, 25.0, 17.0, 0.0);
        let steps = v["steps"].as_array().expect("list");
        assert_eq!(steps.len(), p.len());
        for (t, s) in steps.iter().enumerate() {
            let lo = (t + 1).saturating_sub(3);
            assert_eq!(
                s,
                &json!({"t": t, "recent": (lo..=t).collect::<Vec<_>>(), "route": online[t]})
            );
        }
    }
}

#[test]
fn bad_inputs_fail_with_the_file_and_field() {
    let f = temp_file("bad.json", r#"{"positions": [[0, 0, 0], [1, null, 0]]}"#);
    let out = xtask(&["anchors", "--input", f.to_str().expect("utf-8")]);
    assert!(!out.status.success());
    assert!(out.stdout.is_empty());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad.json") && err.contains("positions[1][1]"),
        "{err}"
    );

    let out = xtask(&["anchors", "--input", "no/such/file.json"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("no/such/file.json"));

    let out = xtask(&["anchors", "--input", EXAMPLE, "--coverage-spacing", "0"]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("coverage_spacing_m"));

    let good = std::fs::read_to_string("../datasets/examples/episodes.jsonl").expect("example");
    let first = good.lines().next().expect("a line");
    let mut bad: Value = serde_json::from_str(first).expect("json");
    bad["id"] = json!("another");
    bad["stopped"] = json!("yes");
    let f = temp_file("bad.jsonl", &format!("{first}\n{bad}\n"));
    let out = xtask(&["bench-metrics", "--episodes", f.to_str().expect("utf-8")]);
    assert!(!out.status.success());
    assert!(out.stdout.is_empty());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("line 2") && err.contains("stopped"), "{err}");
}

#[test]
fn episode_positions_past_their_stream_are_refused() {
    // Seed 10 would start the training stream at 1,000,000: the seen
    // evaluation episodes. Refused before anything is written.
    let dir = std::env::temp_dir().join(format!("forefly-gen-seed-{}", std::process::id()));
    for (seed, episodes) in [("10", "1"), ("9", "100001"), ("18446744073709551615", "1")] {
        refused(
            &[
                "gen-data",
                "--out",
                s(&dir),
                "--seed",
                seed,
                "--episodes",
                episodes,
            ],
            &["--seed", "1000000"],
        );
        assert!(!dir.exists(), "nothing written for seed {seed}");
    }
    // A non-empty --out is refused; --force replaces the dataset there,
    // stale episodes included, and leaves the user's other files.
    let generate = |force: bool| {
        let mut args = vec![
            "gen-data",
            "--out",
            dir.to_str().expect("utf-8"),
            "--episodes",
            "1",
            "--size",
            "16",
        ];
        if force {
            args.push("--force");
        }
        xtask(&args)
    };
    let first = generate(false);
    assert!(
        first.status.success(),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    let stale = dir.join("episodes").join("stale-episode");
    std::fs::create_dir_all(&stale).expect("stale");
    std::fs::write(dir.join("notes.txt"), "mine").expect("notes");
    refused(
        &[
            "gen-data",
            "--out",
            s(&dir),
            "--episodes",
            "1",
            "--size",
            "16",
        ],
        &["not empty", "--force"],
    );
    assert!(stale.exists(), "nothing removed without --force");
    let forced = generate(true);
    assert!(
        forced.status.success(),
        "{}",
        String::from_utf8_lossy(&forced.stderr)
    );
    assert!(!stale.exists(), "the stale episode is gone");
    assert!(dir.join("manifest.json").is_file() && dir.join("notes.txt").is_file());
    std::fs::remove_dir_all(&dir).expect("clean up");

    // An evaluation position that would wrap around into the training stream.
    refused(
        &[
            "render",
            "--episode",
            "18446744073709551615",
            "--out",
            s(&dir),
        ],
        &["out of range", "18446744073709551615"],
    );
    assert!(!dir.exists());
}

#[test]
fn bench_metrics_prints_the_table_and_writes_json() {
    let out_json = Scratch::dir("report").within("report.json");
    let out = xtask(&[
        "bench-metrics",
        "--episodes",
        "../datasets/examples/episodes.jsonl",
        "--json",
        out_json.to_str().expect("utf-8"),
    ]);
    assert!(out.status.success());
    let table = String::from_utf8(out.stdout).expect("utf-8");
    // The metrics table (7 lines), a blank line, a title, a blank line and
    // the table of how the episodes ended (7 lines).
    assert_eq!(table.lines().count(), 17, "{table}");
    assert!(table.contains("| unseen_object | 1 | 10.00 | 100.00 | 100.00 |"));
    assert!(table.contains("How the episodes ended"), "{table}");
    let v: Value =
        serde_json::from_str(&std::fs::read_to_string(&out_json).expect("written")).expect("json");
    assert_eq!(v["all"]["full"]["n"], json!(6));
    assert_eq!(v["unseen_object"]["easy"], json!({"n": 0}));
    assert_eq!(v["unseen"]["full"]["n"], json!(3));
}

#[test]
fn bench_metrics_and_plot_refuse_what_would_lose_data() {
    // The report written over its own input.
    let copy = temp_file(
        "own-input.jsonl",
        &std::fs::read_to_string("../datasets/examples/episodes.jsonl").expect("example"),
    );
    let before = std::fs::read(&copy).expect("copy");
    let p = copy.to_str().expect("utf-8");
    refused(
        &["bench-metrics", "--episodes", p, "--json", p],
        &["overwrite"],
    );
    assert_eq!(std::fs::read(&copy).expect("kept"), before);
    // An empty file: an error, not a table of dashes.
    let empty = temp_file("empty.jsonl", "\n\n");
    refused(
        &["bench-metrics", "--episodes", s(&empty)],
        &["no episodes"],
    );

    // plot: a side that would overflow, and ids that map to one file name.
    let dir = std::env::temp_dir().join(format!("forefly-plot-ids-{}", std::process::id()));
    refused(
        &["plot", "--episodes", p, "--out", s(&dir), "--size", "40000"],
        &["--size 40000"],
    );
    let good = std::fs::read_to_string("../datasets/examples/episodes.jsonl").expect("example");
    let first: Value = serde_json::from_str(good.lines().next().expect("a line")).expect("json");
    let lines: Vec<String> = ["a/b", "a_b", "a?b"]
        .iter()
        .map(|id| {
            let mut e = first.clone();
            e["id"] = json!(id);
            e.to_string()
        })
        .collect();
    let ids = temp_file("odd-ids.jsonl", &lines.join("\n"));
    let out = xtask(&[
        "plot",
        "--episodes",
        ids.to_str().expect("utf-8"),
        "--out",
        dir.to_str().expect("utf-8"),
        "--size",
        "64",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .expect("plots")
        .map(|f| f.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names.len(), 3, "{names:?}");
    assert!(names.contains(&"a_b.png".to_string()), "{names:?}");
    // The same id twice is refused, naming the line.
    let twice = temp_file("twice.jsonl", &format!("{}\n{}", lines[1], lines[1]));
    refused(
        &[
            "plot",
            "--episodes",
            s(&twice),
            "--out",
            s(&dir),
            "--size",
            "64",
        ],
        &["line 2", "duplicate"],
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn eval_writes_bench_metrics_episodes_that_recompute_the_table() {
    let out = Scratch::dir("eval").within("episodes.jsonl");
    let o = xtask(&[
        "eval",
        "--policy",
        "expert",
        "--split",
        "all",
        "--episodes",
        "2",
        "--out",
        out.to_str().expect("utf-8"),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let table = String::from_utf8(o.stdout).expect("utf-8");
    assert!(
        table.contains("| all | 6 | 0.00 | 100.00 | 100.00 |"),
        "{table}"
    );
    let again = xtask(&["bench-metrics", "--episodes", out.to_str().expect("utf-8")]);
    assert_eq!(String::from_utf8(again.stdout).expect("utf-8"), table);
    for (policy, args) in [("random", vec!["--seed", "3"]), ("fixed", vec![])] {
        let mut a = vec![
            "eval",
            "--policy",
            policy,
            "--split",
            "seen",
            "--episodes",
            "3",
        ];
        a.extend(args);
        let o = xtask(&a);
        assert!(o.status.success());
        assert!(String::from_utf8_lossy(&o.stdout).contains("| seen | 3 |"));
    }
    let o = xtask(&["eval", "--policy", "nope"]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("unknown policy"));
    let o = xtask(&["eval", "--split", "train"]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("unknown split"));
    // A negative number is a value, refused by its own check.
    let o = xtask(&["eval", "--radius", "-1", "--episodes", "1"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("success_radius_m"),
        "{err}"
    );
    assert!(!err.contains("unexpected argument"), "{err}");
    let o = xtask(&["eval", "--help"]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("checkpoint"));
}

#[test]
fn eval_flies_held_out_training_episodes_on_request() {
    let o = xtask(&[
        "eval",
        "--policy",
        "expert",
        "--training-after",
        "250",
        "--episodes",
        "2",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(
        table.contains("| seen | 2 | 0.00 | 100.00 | 100.00 |"),
        "{table}"
    );
    refused(
        &["eval", "--training-after", "0", "--split", "unseen_map"],
        &["--training-after", "training split"],
    );
    // Past the training stream's million episodes: the position is named.
    refused(
        &[
            "eval",
            "--policy",
            "expert",
            "--training-after",
            "999999",
            "--episodes",
            "2",
        ],
        &["1000000"],
    );
    refused(
        &[
            "eval",
            "--training-after",
            "18446744073709551615",
            "--episodes",
            "1",
        ],
        &["--training-after", "overflows"],
    );
}

#[test]
fn bench_step_times_a_closed_loop_step() {
    let o = xtask(&["bench-step", "--episodes", "1", "--rounds", "2"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    // One row per round (the same episodes, so the same steps), the verdict
    // on their median.
    let rows: Vec<&str> = out
        .lines()
        .filter(|l| l.starts_with("| default tiny, fresh weights | flex | 1 |"))
        .collect();
    assert_eq!(rows.len(), 2, "{out}");
    assert!(
        rows[0].starts_with("| default tiny, fresh weights | flex | 1 | 1 | 1 |"),
        "{out}"
    );
    assert!(
        rows[1].starts_with("| default tiny, fresh weights | flex | 1 | 2 | 1 |"),
        "{out}"
    );
    let steps = |row: &str| row.split('|').nth(6).map(str::trim).map(str::to_owned);
    assert_eq!(steps(rows[0]), steps(rows[1]), "{out}");
    assert!(
        out.contains("ms a step (median of 2 rounds) against the target of 5 ms on one core"),
        "{out}"
    );
    refused(&["bench-step", "--threads", "0"], &["--threads"]);
    refused(&["bench-step", "--rounds", "0"], &["--rounds"]);
    // The evaluation's batched step: also per episode state.
    let o = xtask(&[
        "bench-step",
        "--episodes",
        "2",
        "--lockstep",
        "2",
        "--threads",
        "2",
        "--rounds",
        "1",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("| default tiny, fresh weights | flex | 2 | 1 | 2 |")
            && out.contains("lockstep steps of up to 2: per state world"),
        "{out}"
    );
    refused(&["bench-step", "--lockstep", "0"], &["--lockstep"]);
}

#[test]
fn bad_device_lists_are_refused_before_anything_runs() {
    let out = Scratch::fresh("devices");
    for (devices, needle) in [
        ("flex:1", "flex has one device"),
        ("flex,cuda", "expected flex, ndarray or wgpu"),
        ("wgpu:x", "`x` is not a device index"),
    ] {
        let o = xtask(&["train", "--devices", devices, "--out", s(&out)]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{devices}");
        assert!(!err.contains("panicked"), "{devices}: {err}");
        assert!(err.contains(needle), "{devices}: {err}");
        assert!(!out.exists(), "{devices}: a run folder was written");
    }
    let o = xtask(&["train", "--devices", "flex", "--device", "ndarray"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("cannot be used with"));
}

#[test]
fn render_writes_views_and_the_map() {
    let dir = Scratch::fresh("render");
    let o = xtask(&[
        "render",
        "--split",
        "unseen_map",
        "--episode",
        "1",
        "--step",
        "5",
        "--size",
        "24",
        "--map-size",
        "200",
        "--out",
        dir.to_str().expect("utf-8"),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: Value = serde_json::from_slice(&o.stdout).expect("json");
    assert_eq!(v["files"].as_array().expect("list").len(), 11);
    for name in ["front.png", "down_depth.png", "map.png"] {
        let bytes = std::fs::read(dir.join(name)).expect("written");
        assert_eq!(&bytes[1..4], b"PNG");
    }
}

#[test]
fn llm_logits_without_tokens_is_an_error() {
    // Exit 1 and nothing on stdout: no empty logits printed.
    refused(
        &[
            "llm-logits",
            "--model",
            "../crates/forefly-model/tests/fixtures/llama-tiny",
        ],
        &["--tokens"],
    );
}

#[test]
fn llm_logits_prints_transformers_logits() {
    let fixtures = "../crates/forefly-model/tests/fixtures";
    let reference: Value = serde_json::from_str(
        &std::fs::read_to_string(format!("{fixtures}/logits.json")).expect("fixture"),
    )
    .expect("json");
    let tokens: Vec<String> = reference["llama-tiny"]["tokens"]
        .as_array()
        .expect("tokens")
        .iter()
        .map(|t| t.to_string())
        .collect();
    let model = format!("{fixtures}/llama-tiny-sharded");
    let v = stdout_json(&xtask(&[
        "llm-logits",
        "--model",
        &model,
        "--tokens",
        &tokens.join(","),
    ]));
    let got = v["logits"].as_array().expect("rows");
    let want = reference["llama-tiny"]["logits"].as_array().expect("rows");
    assert_eq!(got.len(), want.len());
    for (g, w) in got.iter().zip(want) {
        for (a, b) in g
            .as_array()
            .expect("row")
            .iter()
            .zip(w.as_array().expect("row"))
        {
            let (a, b) = (a.as_f64().expect("f"), b.as_f64().expect("f"));
            assert!((a - b).abs() < 1e-4, "{a} vs {b}");
        }
    }
    refused(
        &["llm-logits", "--model", &model, "--tokens", "1,999"],
        &["outside the vocabulary"],
    );
    refused(
        &[
            "llm-logits",
            "--model",
            &model,
            "--tokens",
            "1",
            "--device",
            "tpu",
        ],
        &["expected flex, ndarray or wgpu"],
    );
}

#[test]
fn report_leaves_the_committed_docs_unchanged() {
    // The generated tables of docs/ are what docs/runs/ gives: `cargo xtask
    // report` would rewrite nothing.
    let out = xtask(&["report", "--check"]);
    assert!(
        out.status.success(),
        "docs/ differ from `cargo xtask report` (run it and commit): {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn report_rewrites_a_stale_table_and_refuses_a_bad_manifest() {
    let dir = Scratch::dir("report");
    let root: &std::path::Path = &dir;
    let runs = root.join("docs/runs");
    std::fs::create_dir_all(&runs).expect("docs/runs");
    let results = json!({
        "forefly": {"seen": {"full": {"n": 2, "sr": 50.0, "ne": 30.0, "spl": 40.0}}},
        "run": {"timings_s": {"total": 480.0}}
    });
    std::fs::write(runs.join("s0.json"), results.to_string()).expect("results");
    let manifest = json!({"d": {"command": "cargo xtask train", "commit": "abc1234",
        "machine": "test host", "date": "2026-12-20", "seeds": {"0": "s0.json"}}});
    std::fs::write(runs.join("manifest.json"), manifest.to_string()).expect("manifest");
    let page = root.join("docs/page.md");
    std::fs::write(
        &page,
        "# P\n<!-- report:d-run -->\nstale\n<!-- /report:d-run -->\nend\n",
    )
    .expect("page");
    let root_arg = s(root);
    let check = xtask(&["report", "--root", root_arg, "--check"]);
    assert!(!check.status.success());
    assert!(
        String::from_utf8_lossy(&check.stderr).contains("page.md"),
        "{}",
        String::from_utf8_lossy(&check.stderr)
    );
    let out = xtask(&["report", "--root", root_arg]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&page).expect("page");
    assert!(text.contains("| commit | `abc1234` |"), "{text}");
    assert!(text.contains("| seeds | 0 (end to end 480 s) |\n<!-- /report:d-run -->\nend\n"));
    assert!(
        xtask(&["report", "--root", root_arg, "--check"])
            .status
            .success()
    );
    // A manifest field it does not know is refused, naming it.
    let bad = json!({"d": {"command": "c", "commit": "c", "machine": "m", "date": "d",
        "seeds": {"0": "s0.json"}, "comit": "typo"}});
    std::fs::write(runs.join("manifest.json"), bad.to_string()).expect("manifest");
    let refused = xtask(&["report", "--root", root_arg]);
    assert!(!refused.status.success());
    assert!(
        String::from_utf8_lossy(&refused.stderr).contains("unknown field `comit`"),
        "{}",
        String::from_utf8_lossy(&refused.stderr)
    );
}

/// `train --data` on a folder of evaluation episodes is refused before
/// anything is trained, naming the folder's first evaluation episode.
#[test]
fn training_on_evaluation_episodes_is_refused() {
    let tmp = tempfile::tempdir().expect("tmp");
    let data = tmp.path().join("eval-data");
    let made = xtask(&[
        "gen-data",
        "--out",
        s(&data),
        "--episodes",
        "1",
        "--size",
        "16",
        "--split",
        "unseen_object",
        "--purpose",
        "eval",
    ]);
    assert!(
        made.status.success(),
        "{}",
        String::from_utf8_lossy(&made.stderr)
    );
    let run = tmp.path().join("run");
    refused(
        &[
            "train",
            "--data",
            s(&data),
            "--out",
            s(&run),
            "--episodes",
            "1",
        ],
        &["unseen_object-", "evaluation episode", "eval-data"],
    );
    assert!(!run.join("model").exists(), "nothing trained");
}
