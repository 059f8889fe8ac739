//! Aggregation over groups and subsets, with exact expected values.

use forefly_metrics::{
    Episode, EpisodeMetric, Evaluation, Group, Outcome, Point3, Protocol, Split, Subset,
    standard_metrics,
};
use serde_json::json;

fn line(id: &str, split: Split, gt_len: f64, stop_at: f64, stopped: bool) -> Episode {
    Episode {
        id: id.into(),
        split,
        gt_path: vec![Point3::origin(), Point3::new(gt_len, 0.0, 0.0)],
        target: Point3::new(gt_len, 0.0, 0.0),
        path: vec![Point3::origin(), Point3::new(stop_at, 0.0, 0.0)],
        stopped,
        collided: false,
    }
}

fn episodes() -> Vec<Episode> {
    vec![
        // seen, easy (100 m): stops 10 m short -> success, SPL 80/90.
        line("s1", Split::Seen, 100.0, 90.0, true),
        // seen, hard (300 m): stops 100 m short -> failure, NE 100.
        line("s2", Split::Seen, 300.0, 200.0, true),
        // unseen_map, hard (400 m): reaches the target but never stops -> oracle only.
        line("m1", Split::UnseenMap, 400.0, 400.0, false),
        // unseen_object, easy (50 m): exactly there -> success, SPL 30/50.
        line("o1", Split::UnseenObject, 50.0, 50.0, true),
    ]
}

#[test]
fn exact_values_per_group_and_subset() {
    let mut ev = Evaluation::new(Protocol::default()).expect("valid protocol");
    for e in episodes() {
        ev.add(&e).expect("valid episode");
    }
    let r = ev.report();
    let v = |g, s, k| r.value(g, s, k).expect("present");
    assert_eq!(r.get(Group::All, Subset::Full).n, 4);
    assert_eq!(
        v(Group::All, Subset::Full, "ne"),
        (10.0 + 100.0 + 0.0 + 0.0) / 4.0
    );
    assert_eq!(v(Group::All, Subset::Full, "sr"), 50.0);
    assert_eq!(v(Group::All, Subset::Full, "osr"), 75.0);
    assert_eq!(
        v(Group::All, Subset::Full, "spl"),
        (80.0 / 90.0 + 30.0 / 50.0) / 4.0 * 100.0
    );
    assert_eq!(v(Group::Seen, Subset::Easy, "sr"), 100.0);
    assert_eq!(v(Group::Seen, Subset::Hard, "ne"), 100.0);
    assert_eq!(r.get(Group::Unseen, Subset::Full).n, 2);
    assert_eq!(v(Group::Unseen, Subset::Full, "sr"), 50.0);
    assert_eq!(v(Group::Unseen, Subset::Full, "osr"), 100.0);
    // unseen_map has no easy episode: n = 0 and nothing else.
    assert_eq!(r.get(Group::UnseenMap, Subset::Easy).n, 0);
    assert_eq!(r.value(Group::UnseenMap, Subset::Easy, "ne"), None);

    let j = r.to_json();
    assert_eq!(j["unseen_map"]["easy"], json!({"n": 0}));
    assert_eq!(
        j["unseen_object"]["full"],
        json!({"n": 1, "ne": 0.0, "sr": 100.0, "osr": 100.0, "spl": 60.0})
    );
    let keys: Vec<&String> = j.as_object().expect("object").keys().collect();
    assert_eq!(
        keys,
        ["all", "seen", "unseen_map", "unseen_object", "unseen"]
    );

    let md = r.to_markdown();
    assert!(
        md.starts_with("| Split | Full n | Full NE↓ | Full SR↑ | Full OSR↑ | Full SPL↑ | Easy n |")
    );
    assert!(
        md.contains("| unseen_map | 1 | 0.00 | 0.00 | 100.00 | 0.00 | 0 | – | – | – | – | 1 |")
    );
    assert_eq!(md.lines().count(), 2 + 5);
}

#[test]
fn hard_threshold_is_configurable() {
    let p = Protocol {
        hard_from_m: 500.0,
        ..Protocol::default()
    };
    let mut ev = Evaluation::new(p).expect("valid protocol");
    for e in episodes() {
        ev.add(&e).expect("valid episode");
    }
    assert_eq!(ev.report().get(Group::All, Subset::Hard).n, 0);
}

/// A new metric is one type: the share of episodes that came within the
/// radius but did not succeed (missed stops).
struct MissedStopRate;

impl EpisodeMetric for MissedStopRate {
    fn key(&self) -> &'static str {
        "msr"
    }
    fn label(&self) -> &'static str {
        "MSR↓"
    }
    fn scale(&self) -> f64 {
        100.0
    }
    fn score(&self, o: &Outcome) -> f64 {
        f64::from(u8::from(o.oracle_success && !o.success))
    }
}

#[test]
fn metrics_compose() {
    let mut metrics = standard_metrics();
    metrics.push(Box::new(MissedStopRate));
    let mut ev = Evaluation::with_metrics(Protocol::default(), metrics).expect("valid");
    for e in episodes() {
        ev.add(&e).expect("valid episode");
    }
    let r = ev.report();
    assert_eq!(r.value(Group::All, Subset::Full, "msr"), Some(25.0));
    assert!(r.to_markdown().contains("Full MSR↓"));
    assert_eq!(r.to_json()["all"]["full"]["msr"], json!(25.0));
}
