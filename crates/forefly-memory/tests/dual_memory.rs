//! The dual memory against the literal Algorithm 1, its retention bound, and
//! its errors.

use forefly_anchors::{AnchorConfig, AnchorError, Point3};
use forefly_memory::{DualMemory, FrameTokens, MemoryConfig, MemoryError};
use forefly_testkit::{reference, trajectories};
use proptest::prelude::*;

/// A frame whose tokens name their origin: global `100 * t`, locals `100 * t + k`.
fn frame(t: usize, n: usize) -> FrameTokens<usize> {
    FrameTokens::new(100 * t, (1..=n).map(|k| 100 * t + k).collect())
}

fn config(recent: usize) -> MemoryConfig {
    MemoryConfig {
        recent_frames: recent,
        local_tokens: 3,
        anchors: AnchorConfig::default(),
    }
}

/// Pushes the whole trajectory, checking every step against Algorithm 1 and
/// the retention bound; returns the largest retained count.
fn check_against_reference(p: &[Point3<f64>], recent: usize) -> usize {
    let cfg = config(recent);
    let want = reference::online(p, 20.0, 30.0, 0.0);
    let mut mem = DualMemory::new(cfg).expect("valid");
    let mut max_retained = 0;
    for (t, &q) in p.iter().enumerate() {
        mem.push(q, frame(t, 3)).expect("valid frame");
        let recent_idx: Vec<usize> = mem.recent().map(|(i, _)| i).collect();
        let lo = (t + 1).saturating_sub(recent);
        assert_eq!(
            recent_idx,
            (lo..=t).collect::<Vec<_>>(),
            "recent at t = {t}"
        );
        for (i, f) in mem.recent() {
            assert_eq!(f, &frame(i, 3), "recent tokens of frame {i}");
        }
        let route: Vec<(usize, usize)> = mem.route().map(|(i, g)| (i, *g)).collect();
        let want_route: Vec<(usize, usize)> = want[t].iter().map(|&i| (i, 100 * i)).collect();
        assert_eq!(route, want_route, "route at t = {t}");
        assert!(
            mem.retained_frames() <= recent.min(t + 1) + mem.route_len() + 2,
            "t = {t}: retained {} > R + |A_t| + 2",
            mem.retained_frames()
        );
        max_retained = max_retained.max(mem.retained_frames());
    }
    max_retained
}

#[test]
fn matches_algorithm_1_on_grid_walks_with_hovering() {
    for seed in 0..40 {
        let p = trajectories::grid_walk(seed, 150, 12, 0.3);
        check_against_reference(&p, 5);
    }
}

#[test]
fn matches_algorithm_1_on_smooth_flights() {
    for seed in 0..20 {
        let p = trajectories::smooth_flight(seed, 150, 6.0);
        check_against_reference(&p, 5);
        check_against_reference(&p, 1);
    }
}

#[test]
fn edge_cases_one_two_and_all_hover() {
    check_against_reference(&[Point3::new(1.0, 2.0, 3.0)], 5);
    check_against_reference(&[Point3::origin(), Point3::new(50.0, 0.0, 0.0)], 5);
    check_against_reference(&vec![Point3::new(4.0, 4.0, 4.0); 30], 5);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn matches_algorithm_1_on_random_grid_steps(
        steps in prop::collection::vec((0usize..3, -15i32..=15), 0..100),
        recent in 1usize..8,
    ) {
        let mut p = Point3::new(0.0, 0.0, 0.0);
        let mut traj = vec![p];
        for (axis, n) in steps {
            p[axis] += f64::from(n);
            traj.push(p);
        }
        check_against_reference(&traj, recent);
    }
}

#[test]
fn retention_stays_bounded_on_100k_steps() {
    // A long flight of straight legs and turns, then one with long hovers.
    let city = trajectories::city_route(7, 100_000, 40, 3.0);
    let hover = trajectories::grid_walk(3, 100_000, 6, 0.6);
    for p in [city, hover] {
        let mut mem = DualMemory::new(config(5)).expect("valid");
        for (t, &q) in p.iter().enumerate() {
            mem.push(q, frame(t, 3)).expect("valid frame");
            assert!(mem.retained_frames() <= 5 + mem.route_len() + 2, "t = {t}");
        }
        let route = mem.route_len();
        let retained = mem.retained_frames();
        eprintln!("100k steps: |A_t| = {route}, retained frames = {retained}");
        // Far fewer than the 100,000 frames a naive cache would hold.
        assert!(retained <= route + 7);
        assert!(retained < 100_000 / 4);
    }
}

#[test]
fn straight_flight_retains_r_plus_anchors_plus_current() {
    // 10 m steps: a coverage anchor every 3 states; exact counts.
    let p = trajectories::straight(1000, 10.0);
    let mut mem = DualMemory::new(config(5)).expect("valid");
    for (t, &q) in p.iter().enumerate() {
        mem.push(q, frame(t, 3)).expect("valid frame");
    }
    // A_999 = {0, 3, 6, ..., 996}: the start and 332 coverage anchors.
    let route: Vec<usize> = mem.route().map(|(i, _)| i).collect();
    assert_eq!(route, (0..=996).step_by(3).collect::<Vec<_>>());
    // 5 recent frames + 333 route globals + the current state as a candidate.
    assert_eq!(mem.retained_frames(), 5 + 333 + 1);
}

#[test]
fn bad_frames_are_typed_errors_and_change_nothing() {
    let mut mem = DualMemory::new(config(5)).expect("valid");
    mem.push(Point3::origin(), frame(0, 3)).expect("valid");
    let err = mem.push(Point3::new(1.0, 0.0, 0.0), frame(1, 2));
    assert_eq!(
        err,
        Err(MemoryError::LocalTokenCount {
            index: 1,
            expected: 3,
            got: 2
        })
    );
    let err = mem.push(Point3::new(1.0, f64::INFINITY, 0.0), frame(1, 3));
    assert!(matches!(
        err,
        Err(MemoryError::Anchor(AnchorError::NonFinite { index: 1, .. }))
    ));
    assert_eq!(mem.len(), 1);
    assert_eq!(mem.recent().len(), 1);
    let cfg = MemoryConfig {
        recent_frames: 0,
        ..config(5)
    };
    assert!(matches!(
        DualMemory::<usize>::new(cfg),
        Err(MemoryError::InvalidConfig {
            field: "recent_frames",
            ..
        })
    ));
}
