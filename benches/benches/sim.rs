//! The built-in world: five 32x32 views per frame (target <= 5 ms on one
//! core), a 48x48 frame, expert queries, and whole episodes per second
//! (sampling, planning and a closed-loop expert rollout, with and without
//! rendering). Ends by printing the frame time against the 5 ms budget,
//! measured in this run.

#![allow(missing_docs)] // criterion_group! generates undocumented items

use std::hint::black_box;
use std::sync::Arc;
use std::time::Instant;

use criterion::{Criterion, Throughput, criterion_group};
use forefly_metrics::Split;
use forefly_sim::{
    CameraConfig, EnvConfig, ExpertPolicy, PlannerConfig, Purpose, Renderer, SimEnv, World,
    find_episode, rollout,
};

fn setup() -> (World, forefly_sim::EpisodeSpec) {
    let planner = PlannerConfig::default();
    let (world, spec) = find_episode(Split::Seen, Purpose::Eval, 3, |s, m| {
        World::for_split(s, m, &planner).map(Arc::new)
    })
    .expect("episode");
    (
        Arc::try_unwrap(world).unwrap_or_else(|w| (*w).clone()),
        spec,
    )
}

fn render(c: &mut Criterion) {
    let (world, spec) = setup();
    let mut g = c.benchmark_group("sim/render");
    let poses: Vec<_> = spec
        .gt_path
        .iter()
        .map(|&p| forefly_sim::Pose {
            position: p,
            yaw_rad: spec.start.yaw_rad,
        })
        .collect();
    for size in [32usize, 48] {
        let r = Renderer::new(CameraConfig {
            width: size,
            height: size,
            ..CameraConfig::default()
        })
        .expect("valid");
        g.throughput(Throughput::Elements(1));
        let mut k = 0;
        g.bench_function(format!("five_views_{size}x{size}"), |b| {
            b.iter(|| {
                k = (k + 1) % poses.len();
                r.render_all(&world.city, &world.scene, black_box(&poses[k]))
            })
        });
    }
    g.finish();
}

fn expert(c: &mut Criterion) {
    let (world, spec) = setup();
    let goal = *spec.gt_path.last().expect("route");
    let e = forefly_sim::Expert::new(&world.city, &world.occupancy, &goal, &world.planner)
        .expect("plannable");
    let mut g = c.benchmark_group("sim/expert");
    g.bench_function("plan_distance_field", |b| {
        b.iter(|| {
            forefly_sim::Expert::new(
                &world.city,
                &world.occupancy,
                black_box(&goal),
                &world.planner,
            )
        })
    });
    let pose = spec.start;
    g.bench_function("action_from_pose", |b| {
        b.iter(|| e.action(black_box(&pose)))
    });
    g.finish();
}

fn episodes(c: &mut Criterion) {
    let mut g = c.benchmark_group("sim/episodes");
    g.sample_size(10);
    for render in [false, true] {
        let mut env = SimEnv::new(EnvConfig {
            render,
            ..EnvConfig::default()
        })
        .expect("valid");
        let mut k = 0;
        g.throughput(Throughput::Elements(1));
        g.bench_function(format!("sample_and_expert_rollout_render={render}"), |b| {
            b.iter(|| {
                k += 1;
                // A fresh world every time: generation and planning are part of the cost.
                let planner = PlannerConfig::default();
                let (_, spec) = find_episode(Split::Seen, Purpose::Train, k, |s, m| {
                    World::for_split(s, m, &planner).map(Arc::new)
                })
                .expect("episode");
                rollout(&mut env, &mut ExpertPolicy::new(), &spec).expect("rollout")
            })
        });
    }
    g.finish();
}

fn budget_summary() {
    let (world, spec) = setup();
    let r = Renderer::new(CameraConfig {
        width: 32,
        height: 32,
        ..CameraConfig::default()
    })
    .expect("valid");
    let mut samples: Vec<f64> = spec
        .gt_path
        .iter()
        .cycle()
        .take(301)
        .map(|&p| {
            let pose = forefly_sim::Pose {
                position: p,
                yaw_rad: spec.start.yaw_rad,
            };
            let t = Instant::now();
            black_box(r.render_all(&world.city, &world.scene, &pose));
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    samples.sort_by(f64::total_cmp);
    let median = samples[samples.len() / 2];
    eprintln!(
        "five 32x32 views: median {median:.3} ms per frame, {:.2}x the 5 ms budget",
        median / 5.0
    );
}

criterion_group!(
    name = benches;
    config = Criterion::default();
    targets = render, expert, episodes
);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
    budget_summary();
}
