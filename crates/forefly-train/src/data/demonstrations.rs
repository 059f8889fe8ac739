//! Expert demonstrations with every view rendered along the expert route
//! (the world's ground truth), in memory or written as a dataset folder.

use std::path::Path;

use forefly_data::{
    EPISODE_FORMAT, EpisodeData, EpisodeMeta, Frames, MapRecord, PoseRecord, TargetRecord,
    write_episode, write_manifest,
};
use forefly_metrics::Split;
use forefly_sim::{CameraConfig, EpisodeSpec, PlannerConfig, Purpose, Renderer, World, WorldCache};

use crate::error::Result;
use crate::observer::Observer;

/// Which demonstrations to render.
#[derive(Debug, Clone, PartialEq)]
pub struct DemonstrationSet {
    /// The splits, each contributing [`DemonstrationSet::per_split`].
    pub splits: Vec<Split>,
    /// Training demonstrations or evaluation episodes.
    pub purpose: Purpose,
    /// Episodes per split.
    pub per_split: usize,
    /// Index of the first episode in each split's stream.
    pub first: usize,
    /// View side, pixels.
    pub view_px: usize,
    /// Rendering threads (1 to 16).
    pub threads: usize,
}

impl DemonstrationSet {
    /// The first `n` training demonstrations (seen split) at `view_px`.
    pub fn training(n: usize, view_px: usize, threads: usize) -> Self {
        Self {
            splits: vec![Split::Seen],
            purpose: Purpose::Train,
            per_split: n,
            first: 0,
            view_px,
            threads,
        }
    }
}

/// The demonstration of `spec` in `world`: the expert route's poses (the
/// yaw following the motion, [`EpisodeSpec::route_poses`]) and the five views
/// of each (RGB, depth as TravelUAV's bytes, semantics).
pub fn demonstration(world: &World, spec: &EpisodeSpec, renderer: &Renderer) -> EpisodeData {
    let poses = spec.route_poses();
    let cam = renderer.config();
    let (w, h) = (cam.width, cam.height);
    let n = poses.len() * 5 * w * h;
    let (mut rgb, mut depth, mut semantic) = (
        Vec::with_capacity(3 * n),
        Vec::with_capacity(n),
        Vec::with_capacity(n),
    );
    for pose in &poses {
        for img in renderer.render_all(&world.city, &world.scene, pose) {
            rgb.extend_from_slice(&img.rgb);
            depth.extend(img.depth_m.iter().map(|&d| forefly_data::depth_byte(d)));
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

/// Renders the demonstrations of `set` on its threads (each with its own
/// world cache), handing each to `keep` as it is done; returns what `keep`
/// returned, in episode order (split by split). The observer's task is
/// `"gen-data"`, one unit per episode.
pub fn render_demonstrations<T: Send>(
    set: &DemonstrationSet,
    observer: &dyn Observer,
    keep: impl Fn(&EpisodeSpec, EpisodeData) -> Result<T> + Sync,
) -> Result<Vec<T>> {
    let renderer = Renderer::new(CameraConfig {
        width: set.view_px,
        height: set.view_px,
        ..CameraConfig::default()
    })?;
    let jobs: Vec<(Split, usize)> = set
        .splits
        .iter()
        .flat_map(|&s| (0..set.per_split).map(move |k| (s, set.first + k)))
        .collect();
    observer.task("gen-data", jobs.len(), 0);
    let out = crate::data::striped::striped_map(
        &jobs,
        set.threads,
        "demonstration rendering",
        || WorldCache::new(PlannerConfig::default()),
        |worlds, &(split, k)| {
            let (world, spec) = worlds.episode(split, set.purpose, k)?;
            let ep = demonstration(&world, &spec, &renderer);
            let kept = keep(&spec, ep)?;
            observer.advance(None);
            Ok(kept)
        },
    );
    observer.task_done();
    out
}

/// Renders `set` into the dataset folder `out` (`episodes/<id>/` and
/// `manifest.json`, the format `forefly_data::read_dataset` reads); returns
/// the ids in order.
pub fn write_dataset(
    out: &Path,
    set: &DemonstrationSet,
    observer: &dyn Observer,
) -> Result<Vec<String>> {
    let ids = render_demonstrations(set, observer, |spec, ep| {
        write_episode(&out.join("episodes").join(&spec.id), &ep)?;
        Ok(spec.id.clone())
    })?;
    write_manifest(out, &ids)?;
    Ok(ids)
}
