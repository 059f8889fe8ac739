//! Anchor throughput: offline positions/s at T = 200 and T = 100,000, online
//! pushes/s around t = 100 and t = 100,000 on one long trajectory, and the
//! dual memory's pushes/s. Ends by printing the per-push cost ratio between
//! t = 1e5 and t = 1e2, both measured in this run.

#![allow(missing_docs)] // criterion_group! generates undocumented items

use std::hint::black_box;
use std::time::Instant;

use criterion::{BatchSize, Criterion, Throughput, criterion_group};
use forefly_anchors::{AnchorConfig, AnchorTracker, Point3, route_anchors};
use forefly_memory::{DualMemory, FrameTokens, MemoryConfig};
use forefly_testkit::trajectories;

/// Pushes timed per batch in the online benchmarks.
const WINDOW: usize = 100;

fn long_route() -> Vec<Point3<f64>> {
    // Straight legs of 40 steps of 3 m with 90-degree turns: 3 coverage
    // anchors and one turn per leg, as in a city flight.
    trajectories::city_route(42, 100_000 + 2 * WINDOW, 40, 3.0)
}

fn tracker_at(p: &[Point3<f64>], t: usize) -> AnchorTracker {
    let mut tr = AnchorTracker::new(&AnchorConfig::default()).expect("valid");
    for &q in &p[..t] {
        tr.push(q).expect("finite");
    }
    tr
}

fn offline(c: &mut Criterion) {
    let route = long_route();
    let cfg = AnchorConfig::default();
    let mut g = c.benchmark_group("anchors/offline");
    for len in [200usize, 100_000] {
        let p = &route[..len];
        g.throughput(Throughput::Elements(len as u64));
        g.bench_function(format!("T={len}"), |b| {
            b.iter(|| route_anchors(black_box(p), &cfg).expect("valid"))
        });
    }
    g.finish();
}

fn online(c: &mut Criterion) {
    let route = long_route();
    let mut g = c.benchmark_group("anchors/online");
    g.throughput(Throughput::Elements(WINDOW as u64));
    for t in [100usize, 100_000] {
        let start = tracker_at(&route, t);
        let next = &route[t..t + WINDOW];
        g.bench_function(format!("push@t={t}"), |b| {
            b.iter_batched_ref(
                || start.clone(),
                |tr| {
                    for &q in next {
                        tr.push(black_box(q)).expect("finite");
                    }
                },
                BatchSize::SmallInput,
            )
        });
    }
    g.finish();
}

fn memory(c: &mut Criterion) {
    let route = long_route();
    let p = &route[..10_000];
    let mut g = c.benchmark_group("memory");
    g.throughput(Throughput::Elements(p.len() as u64));
    g.bench_function("dual_push_10k", |b| {
        b.iter(|| {
            let cfg = MemoryConfig {
                local_tokens: 16,
                ..MemoryConfig::default()
            };
            let mut m = DualMemory::new(cfg).expect("valid");
            for (t, &q) in p.iter().enumerate() {
                m.push(q, FrameTokens::new(t as u32, vec![t as u32; 16]))
                    .expect("valid");
            }
            m.route_len()
        })
    });
    g.finish();
}

/// Median over `reps` of the time per push of `WINDOW` pushes after `t`.
fn per_push_ns(route: &[Point3<f64>], t: usize, reps: usize) -> f64 {
    let start = tracker_at(route, t);
    let next = &route[t..t + WINDOW];
    let mut samples: Vec<f64> = (0..reps)
        .map(|_| {
            let mut batch: Vec<AnchorTracker> = (0..64).map(|_| start.clone()).collect();
            let clock = Instant::now();
            for tr in &mut batch {
                for &q in next {
                    tr.push(black_box(q)).expect("finite");
                }
            }
            clock.elapsed().as_nanos() as f64 / (64 * WINDOW) as f64
        })
        .collect();
    samples.sort_by(f64::total_cmp);
    samples[reps / 2]
}

fn ratio_summary() {
    let route = long_route();
    let (small, large) = (
        per_push_ns(&route, 100, 201),
        per_push_ns(&route, 100_000, 201),
    );
    eprintln!(
        "online per-push cost: t=1e2 {small:.1} ns, t=1e5 {large:.1} ns, ratio t=1e5/t=1e2 = {:.3} (target <= 1.5)",
        large / small
    );
}

criterion_group!(
    name = benches;
    config = Criterion::default();
    targets = offline, online, memory
);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
    ratio_summary();
}
