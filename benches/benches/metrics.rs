//! Metrics throughput: episodes/s scored and aggregated by `Evaluation`.

#![allow(missing_docs)] // criterion_group! generates undocumented items

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use forefly_metrics::{Episode, Evaluation, Point3, Protocol, Split};
use forefly_testkit::trajectories;

fn episodes(n: usize) -> Vec<Episode> {
    (0..n)
        .map(|i| {
            let gt = trajectories::city_route(i as u64, 60, 15, 6.0);
            let path = trajectories::smooth_flight(i as u64, 60, 6.0);
            let target = gt.last().copied().unwrap_or_else(Point3::origin);
            Episode {
                id: format!("ep{i}"),
                split: Split::ALL[i % 3],
                gt_path: gt,
                target,
                path,
                stopped: i % 2 == 0,
                collided: i % 7 == 0,
            }
        })
        .collect()
}

fn evaluate(c: &mut Criterion) {
    let eps = episodes(1000);
    let mut g = c.benchmark_group("metrics");
    g.throughput(Throughput::Elements(eps.len() as u64));
    g.bench_function("evaluate_1000_episodes_60_steps", |b| {
        b.iter(|| {
            let mut ev = Evaluation::new(Protocol::default()).expect("valid");
            for e in &eps {
                ev.add(black_box(e)).expect("valid");
            }
            ev.report()
        })
    });
    g.finish();
}

criterion_group!(benches, evaluate);
criterion_main!(benches);
