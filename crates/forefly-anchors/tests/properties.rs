//! Property tests: the offline construction, the online tracker and the
//! literal reference agree, and the anchor sets keep their invariants.

use forefly_anchors::{AnchorConfig, AnchorTracker, Point3, route_anchors};
use forefly_testkit::reference;
use proptest::prelude::*;

/// Integer-grid steps (exact distances, exact ties, hovering) along random axes.
fn grid_trajectory() -> impl Strategy<Value = Vec<Point3<f64>>> {
    prop::collection::vec((0usize..3, -12i32..=12), 1..80).prop_map(|steps| {
        let mut p = Point3::new(0.0, 0.0, 0.0);
        let mut out = vec![p];
        for (axis, n) in steps {
            p[axis] += f64::from(n);
            out.push(p);
        }
        out
    })
}

/// Float steps of varied length and direction, some exactly zero.
fn float_trajectory() -> impl Strategy<Value = Vec<Point3<f64>>> {
    prop::collection::vec((0.0f64..60.0, -3.2f64..3.2, -0.4f64..0.4, 0u8..10), 0..120).prop_map(
        |steps| {
            let mut p = Point3::new(1.5, -2.25, 30.0);
            let mut out = vec![p];
            for (len, yaw, pitch, hover) in steps {
                if hover != 0 {
                    p += nalgebra::Vector3::new(
                        len * yaw.cos() * pitch.cos(),
                        len * yaw.sin() * pitch.cos(),
                        len * pitch.sin(),
                    );
                }
                out.push(p);
            }
            out
        },
    )
}

fn config() -> impl Strategy<Value = AnchorConfig> {
    (
        prop_oneof![Just(20.0), 1.0f64..180.0],
        prop_oneof![Just(30.0), 1.0f64..50.0],
    )
        .prop_map(|(deg, g)| AnchorConfig::new(deg, g))
}

fn trajectory() -> impl Strategy<Value = Vec<Point3<f64>>> {
    prop_oneof![grid_trajectory(), float_trajectory()]
}

fn online_sets(p: &[Point3<f64>], cfg: &AnchorConfig) -> Vec<Vec<usize>> {
    let mut tr = AnchorTracker::new(cfg).expect("valid config");
    p.iter()
        .map(|&q| {
            tr.push(q).expect("finite");
            tr.memory_anchors().to_vec()
        })
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]

    #[test]
    fn offline_matches_the_literal_reference(p in trajectory(), cfg in config()) {
        let r = route_anchors(&p, &cfg).expect("valid");
        let (turns, events, anchors) = reference::offline(&p, cfg.turn_threshold_deg, cfg.coverage_spacing_m, 0.0);
        prop_assert_eq!(r.turns(), &turns[..]);
        prop_assert_eq!(r.events(), &events[..]);
        prop_assert_eq!(r.anchors(), &anchors[..]);
        prop_assert_eq!(r.kappas(), reference::kappas(&anchors, p.len()));
    }

    #[test]
    fn online_matches_algorithm_1_at_every_step(p in trajectory(), cfg in config()) {
        let got = online_sets(&p, &cfg);
        let want = reference::online(&p, cfg.turn_threshold_deg, cfg.coverage_spacing_m, 0.0);
        prop_assert_eq!(got, want);
    }

    #[test]
    fn final_online_set_plus_last_state_is_the_offline_set(p in trajectory(), cfg in config()) {
        let sets = online_sets(&p, &cfg);
        let mut last = sets.last().cloned().unwrap_or_default();
        let t_last = p.len() - 1;
        if last.last() != Some(&t_last) {
            last.push(t_last);
        }
        let r = route_anchors(&p, &cfg).expect("valid");
        prop_assert_eq!(&last[..], r.anchors());
    }

    #[test]
    fn endpoints_are_anchors_and_coverage_is_strictly_inside(p in trajectory(), cfg in config()) {
        let r = route_anchors(&p, &cfg).expect("valid");
        prop_assert_eq!(r.anchors().first(), Some(&0));
        prop_assert_eq!(r.anchors().last(), Some(&(p.len() - 1)));
        prop_assert!(r.anchors().windows(2).all(|w| w[0] < w[1]));
        for &c in r.coverage() {
            let i = r.events().partition_point(|&e| e < c);
            prop_assert!(i > 0 && i < r.events().len(), "coverage {} outside the events", c);
            prop_assert!(r.events()[i - 1] < c && c < r.events()[i]);
        }
        for t in 0..p.len() {
            match r.kappa(t) {
                Some(k) => prop_assert!(t + 1 < p.len() && k >= 1 && r.anchors().contains(&(t + k))),
                None => prop_assert_eq!(t, p.len() - 1),
            }
        }
    }

    #[test]
    fn no_leakage_at_any_step(p in trajectory(), cfg in config()) {
        let full = route_anchors(&p, &cfg).expect("valid");
        for (t, a_t) in online_sets(&p, &cfg).iter().enumerate() {
            // Only observed states, never the current one (except t = 0)...
            prop_assert!(a_t.iter().all(|&j| j < t || j == 0));
            // ...and exactly what the prefix alone determines: anchors of the
            // prefix treated as a complete trajectory, minus its last state.
            let prefix = route_anchors(&p[..=t], &cfg).expect("valid");
            let mut want: Vec<usize> = prefix.anchors().to_vec();
            if t > 0 { want.pop(); }
            prop_assert_eq!(a_t, &want);
            // Confirmed turns never exceed t - 1 and are true turns of the route.
            prop_assert!(a_t.iter().all(|j| full.anchors().contains(j) || !full.turns().contains(j)));
        }
    }

    #[test]
    fn translation_invariant_on_the_grid(p in grid_trajectory(), dx in -1000i32..1000, dy in -1000i32..1000, dz in -100i32..100, cfg in config()) {
        let shift = nalgebra::Vector3::new(f64::from(dx), f64::from(dy), f64::from(dz));
        let moved: Vec<_> = p.iter().map(|q| q + shift).collect();
        prop_assert_eq!(route_anchors(&p, &cfg).expect("valid"), route_anchors(&moved, &cfg).expect("valid"));
        prop_assert_eq!(online_sets(&p, &cfg), online_sets(&moved, &cfg));
    }

    #[test]
    fn translation_keeps_smooth_flights_anchors(seed in 0u64..1000, shift in prop::array::uniform3(-500.0f64..500.0)) {
        // Float translation perturbs distances by rounding only; away from
        // exact ties the anchors are unchanged. Shifts by powers of two are
        // exact in binary and must not change anything.
        let p = forefly_testkit::trajectories::smooth_flight(seed, 150, 7.0);
        let cfg = AnchorConfig::default();
        let exact = nalgebra::Vector3::new(256.0, -1024.0, 64.0);
        let moved: Vec<_> = p.iter().map(|q| q + exact).collect();
        prop_assert_eq!(route_anchors(&p, &cfg).expect("valid"), route_anchors(&moved, &cfg).expect("valid"));
        let s = nalgebra::Vector3::from(shift);
        let moved: Vec<_> = p.iter().map(|q| q + s).collect();
        let (a, b) = (route_anchors(&p, &cfg).expect("valid"), route_anchors(&moved, &cfg).expect("valid"));
        prop_assert_eq!(a.anchors(), b.anchors());
    }
}
