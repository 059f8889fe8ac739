//! `cargo xtask gen-data`: expert demonstrations in the built-in world,
//! written as a dataset folder (`manifest.json`, `episodes/<id>/`), with the
//! five views of every step rendered along the expert route.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context, Result, bail};
use forefly_data::{
    EPISODE_FORMAT, EpisodeData, EpisodeMeta, Frames, MapRecord, PoseRecord, TargetRecord,
    write_episode, write_manifest,
};
use forefly_metrics::Split;
use forefly_sim::{
    CameraConfig, EpisodeSpec, PlannerConfig, Pose, Purpose, Renderer, World, find_episode,
};

use crate::eval::{parse_splits, progress};

#[derive(clap::Args, Debug)]
pub(crate) struct Args {
    /// Episodes per split.
    #[arg(long, default_value_t = 100)]
    episodes: usize,
    /// Output dataset folder.
    #[arg(long)]
    out: PathBuf,
    /// Shifts the episode stream: seed S yields episodes S*1e5 .. S*1e5 + N.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Split: seen, unseen_map, unseen_object, or all.
    #[arg(long, default_value = "seen")]
    split: String,
    /// `train` (training demonstrations) or `eval` (evaluation episodes).
    #[arg(long, default_value = "train")]
    purpose: String,
    /// View resolution, pixels (the simulator's default camera is 48x48).
    #[arg(long, default_value_t = 48)]
    size: usize,
    /// Worker threads.
    #[arg(long, default_value_t = 2)]
    threads: usize,
}

/// Poses along a route, the yaw following the horizontal motion as the
/// simulator's kinematics do.
pub(crate) fn route_poses(spec: &EpisodeSpec) -> Vec<Pose> {
    let mut yaw = spec.start.yaw_rad;
    let mut out = Vec::with_capacity(spec.gt_path.len());
    for (t, p) in spec.gt_path.iter().enumerate() {
        if t > 0 {
            let d = p - spec.gt_path[t - 1];
            if d.xy().norm() > 1e-3 {
                yaw = d.y.atan2(d.x);
            }
        }
        out.push(Pose {
            position: *p,
            yaw_rad: yaw,
        });
    }
    out
}

/// The demonstration of `spec` with every view rendered.
pub(crate) fn demonstration(world: &World, spec: &EpisodeSpec, renderer: &Renderer) -> EpisodeData {
    let poses = route_poses(spec);
    let cam = renderer.config();
    let (w, h) = (cam.width, cam.height);
    let n = poses.len() * 5 * w * h;
    let (mut rgb, mut depth, mut semantic) = (
        Vec::with_capacity(3 * n),
        Vec::with_capacity(n),
        Vec::with_capacity(n),
    );
    let max = cam.max_depth_m as f32;
    for pose in &poses {
        for img in renderer.render_all(&world.city, &world.scene, pose) {
            rgb.extend_from_slice(&img.rgb);
            depth.extend(
                img.depth_m
                    .iter()
                    .map(|&d| (d.clamp(0.0, max) / max * 255.0).round() as u8),
            );
            semantic.extend_from_slice(&img.semantic);
        }
    }
    let t = spec.target.position;
    EpisodeData {
        meta: EpisodeMeta {
            format: EPISODE_FORMAT.into(),
            id: spec.id.clone(),
            split: spec.split.as_str().into(),
            map: MapRecord {
                name: format!("builtin-{:04}", spec.map_seed),
                seed: Some(spec.map_seed),
            },
            instruction: spec.instruction.clone(),
            target: TargetRecord {
                position: [t.x, t.y, t.z],
                description: spec.target.description.clone(),
                category: spec.target.category.noun().into(),
            },
            poses: poses
                .iter()
                .map(|p| PoseRecord {
                    position: [p.position.x, p.position.y, p.position.z],
                    yaw_rad: p.yaw_rad,
                })
                .collect(),
            width: w,
            height: h,
        },
        frames: Frames {
            steps: poses.len(),
            height: h,
            width: w,
            rgb,
            depth: Some(depth),
            semantic: Some(semantic),
        },
    }
}

/// Generates `n` episodes per split into `out`; returns the ids in order.
pub(crate) fn generate(
    out: &Path,
    splits: &[Split],
    purpose: Purpose,
    n: usize,
    seed: u64,
    size: usize,
    threads: usize,
) -> Result<Vec<String>> {
    let ids = produce(splits, purpose, n, seed, size, threads, |spec, ep| {
        write_episode(&out.join("episodes").join(&spec.id), &ep)
            .with_context(|| format!("writing episode {}", spec.id))?;
        Ok(spec.id.clone())
    })?;
    write_manifest(out, &ids)?;
    Ok(ids)
}

/// Renders `n` demonstrations per split on `threads` threads, handing each
/// to `keep`; returns what `keep` returned, in episode order.
pub(crate) fn produce<T: Send>(
    splits: &[Split],
    purpose: Purpose,
    n: usize,
    seed: u64,
    size: usize,
    threads: usize,
    keep: impl Fn(&EpisodeSpec, EpisodeData) -> Result<T> + Sync,
) -> Result<Vec<T>> {
    let renderer = Renderer::new(CameraConfig {
        width: size,
        height: size,
        ..CameraConfig::default()
    })?;
    let jobs: Vec<(Split, usize)> = splits
        .iter()
        .flat_map(|&s| (0..n).map(move |k| (s, seed as usize * 100_000 + k)))
        .collect();
    let bar = progress(jobs.len(), "gen-data");
    let planner = PlannerConfig::default();
    let threads = threads.clamp(1, 16);
    let results: Vec<Result<Vec<(usize, T)>>> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads)
            .map(|w| {
                let (jobs, renderer, bar, keep) = (&jobs, &renderer, bar.clone(), &keep);
                scope.spawn(move || -> Result<Vec<(usize, T)>> {
                    let mut worlds: HashMap<(u64, Split), Arc<World>> = HashMap::new();
                    let mut done = Vec::new();
                    for (j, &(split, k)) in
                        jobs.iter().enumerate().filter(|(j, _)| j % threads == w)
                    {
                        let (world, spec) = find_episode(split, purpose, k, |s, map| {
                            if let Some(w) = worlds.get(&(map, s)) {
                                return Ok(Arc::clone(w));
                            }
                            let w = Arc::new(World::for_split(s, map, &planner)?);
                            worlds.insert((map, s), Arc::clone(&w));
                            Ok(w)
                        })?;
                        let ep = demonstration(&world, &spec, renderer);
                        done.push((j, keep(&spec, ep)?));
                        bar.inc(1);
                    }
                    Ok(done)
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err(anyhow::anyhow!("a generation thread panicked")))
            })
            .collect()
    });
    bar.finish_and_clear();
    let mut out: Vec<(usize, T)> = Vec::with_capacity(jobs.len());
    for r in results {
        out.extend(r?);
    }
    out.sort_by_key(|(j, _)| *j);
    Ok(out.into_iter().map(|(_, t)| t).collect())
}

pub(crate) fn run(args: &Args) -> Result<()> {
    let splits = parse_splits(&args.split)?;
    let purpose = match args.purpose.as_str() {
        "train" => Purpose::Train,
        "eval" => Purpose::Eval,
        other => bail!("unknown purpose {other:?}: expected train or eval"),
    };
    if purpose == Purpose::Train && splits != [Split::Seen] {
        bail!(
            "training demonstrations come from the seen split only (use --purpose eval for the others)"
        );
    }
    let started = std::time::Instant::now();
    let ids = generate(
        &args.out,
        &splits,
        purpose,
        args.episodes,
        args.seed,
        args.size,
        args.threads,
    )?;
    eprintln!(
        "{} episodes in {:.1} s -> {}",
        ids.len(),
        started.elapsed().as_secs_f64(),
        args.out.display()
    );
    println!(
        "{}",
        serde_json::json!({"episodes": ids.len(), "out": args.out.display().to_string()})
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use forefly_data::{SampleConfig, build_samples, read_dataset};
    use forefly_metrics::{Protocol, Split};
    use forefly_sim::{Action, Env, EnvConfig, SimEnv};
    use nalgebra::Vector3;

    #[test]
    fn replaying_the_labels_in_the_simulator_reproduces_the_route() {
        let planner = PlannerConfig::default();
        let (world, spec) = find_episode(Split::Seen, Purpose::Train, 2, |s, m| {
            World::for_split(s, m, &planner).map(Arc::new)
        })
        .expect("episode");
        let renderer = Renderer::new(CameraConfig::default()).expect("valid");
        let demo = demonstration(&world, &spec, &renderer);
        let samples = build_samples(&demo.meta.id, &demo.meta.poses, &SampleConfig::default())
            .expect("samples");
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
        let ids =
            generate(&out, &[Split::UnseenObject], Purpose::Eval, 2, 0, 16, 2).expect("generate");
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
    }
}
