//! Training on recorded data ([`crate::RunConfig::data`]): a dataset folder of
//! either layout ([`Dataset`]: a `cargo xtask gen-data` folder or TravelUAV's
//! per-trajectory folders) in place of demonstrations rendered from the
//! built-in world, and the open-loop evaluation of a model on such a folder.
//!
//! Episodes are read one at a time, resampled to the encoder's image size,
//! encoded by the frozen `ψ` and cached as features (the run folder's
//! `features/`); only the encoder's pretraining episodes
//! ([`PRETRAIN_MAX_EPISODES`] at most) are in memory at once.

use std::path::{Path, PathBuf};

use burn::tensor::Device;
use forefly_agent::{AgentError, EpisodeFeatures};
use forefly_data::{DatasetLayout, EpisodeData, SampleConfig};
use forefly_metrics::Split;
use forefly_model::{InstructionTokenizer, VisualEncoder};
use forefly_sim::{EpisodeSpec, PlannerConfig, WorldCache, parse_episode_id, sample_episode};
use serde::{Deserialize, Serialize};

use crate::data::demo::Demo;
use crate::data::phrase::target_phrase;
use crate::error::{Result, TrainError, io};

/// What a run trained on, in its folder (`data.json`), beside `results.json`.
pub const DATA_FILE: &str = "data.json";

/// The encoder is pretrained on at most this many episodes' frames (the
/// first training ones), which are the frames held in memory at once.
pub const PRETRAIN_MAX_EPISODES: usize = 256;

/// Which episodes of a dataset of `n` a run trains on and holds out: the
/// last `min(holdout, n - 1)` are held out (at least one is trained on), the
/// first `min(episodes, n - held out)` trained on; any in between are unused.
/// A gen-data folder of `episodes + holdout` training demonstrations
/// therefore splits exactly as the built-in world's stream does.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DataPlan {
    /// Indices trained on.
    pub train: Vec<usize>,
    /// Indices held out (the open-loop diagnostics after every phase).
    pub holdout: Vec<usize>,
}

impl DataPlan {
    /// The plan for `n` episodes.
    pub fn new(n: usize, episodes: usize, holdout: usize) -> Self {
        let held = holdout.min(n.saturating_sub(1));
        let train = episodes.min(n - held);
        Self {
            train: (0..train).collect(),
            holdout: (n - held..n).collect(),
        }
    }
}

/// `data.json`: the dataset a run trained on and how it was used.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DataRecord {
    /// The dataset folder, as given.
    pub dir: PathBuf,
    /// `episodes` or `traveluav`.
    pub layout: String,
    /// Episode ids trained on.
    pub train: Vec<String>,
    /// Episode ids held out.
    pub holdout: Vec<String>,
    /// Episodes of the folder neither trained on nor held out.
    pub unused: usize,
    /// What `ψ` was pretrained on: `dataset` (its semantic and depth
    /// labels) or `built-in world` (the data has none).
    pub encoder_pretrained_on: String,
    /// Whether every episode is one of the built-in world's (a gen-data
    /// folder of this version): DAgger and the held-out closed loop can fly
    /// them.
    pub in_world: bool,
}

impl DataRecord {
    /// Writes `dir/data.json`.
    pub fn save(&self, dir: &Path) -> Result<()> {
        let path = dir.join(DATA_FILE);
        let text = serde_json::to_string_pretty(self).map_err(|e| TrainError::Json {
            path: path.clone(),
            reason: e.to_string(),
        })?;
        forefly_metrics::write_atomic(&path, text.as_bytes()).map_err(io(&path))
    }

    /// Reads `dir/data.json`; `None` when the run did not train on recorded data.
    pub fn load(dir: &Path) -> Result<Option<Self>> {
        let path = dir.join(DATA_FILE);
        if !path.is_file() {
            return Ok(None);
        }
        let bytes = forefly_metrics::read_regular_binary(&path).map_err(io(&path))?;
        serde_json::from_slice(&bytes)
            .map(Some)
            .map_err(|e| TrainError::Json {
                path,
                reason: e.to_string(),
            })
    }
}

/// The built-in world's episodes behind `ids` (what `cargo xtask gen-data`
/// names them), or `None` when any id is not one of its episodes. The
/// poses are compared when the episodes are read ([`matches_world`]).
pub(crate) fn world_specs(ids: &[&str]) -> Option<Vec<EpisodeSpec>> {
    let mut worlds = WorldCache::new(PlannerConfig::default());
    ids.iter()
        .map(|id| {
            let (split, seed, index) = parse_episode_id(id)?;
            let world = worlds.world(split, seed).ok()?;
            sample_episode(&world, split, index)
                .ok()
                .filter(|s| s.id == *id)
        })
        .collect()
}

/// The first id of `ids` that names an episode of the built-in world's
/// evaluation streams (any `unseen_map` or `unseen_object` episode, a
/// `seen` one at or past [`forefly_sim::SEEN_EVAL_OFFSET`]), with its split.
pub(crate) fn first_evaluation_episode<'a>(
    ids: impl IntoIterator<Item = &'a str>,
) -> Option<(&'a str, Split)> {
    ids.into_iter().find_map(|id| {
        let (split, _, index) = parse_episode_id(id)?;
        (split != Split::Seen || index >= forefly_sim::SEEN_EVAL_OFFSET).then_some((id, split))
    })
}

/// Whether a recorded episode follows `spec`'s expert route (a gen-data
/// folder written by another version of the world does not).
pub(crate) fn matches_world(ep: &EpisodeData, spec: &EpisodeSpec) -> bool {
    let route = spec.route_poses();
    route.len() == ep.meta.poses.len()
        && route.iter().zip(&ep.meta.poses).all(|(r, p)| {
            let q = r.position;
            (q.x - p.position[0]).abs() < 1e-6
                && (q.y - p.position[1]).abs() < 1e-6
                && (q.z - p.position[2]).abs() < 1e-6
        })
}

/// `ep` as a demonstration: its views resampled to `encoder`'s size and
/// encoded (`ψ`, 8 frames per forward), its instruction tokenized, the
/// samples of appendix A.1-A.3.
pub(crate) fn recorded_demo(
    ep: &EpisodeData,
    encoder: &VisualEncoder,
    tokenizer: &InstructionTokenizer,
    device: &Device,
    sample: &SampleConfig,
) -> Result<Demo> {
    let size = encoder.image_size();
    let resized;
    let frames = if (ep.frames.width, ep.frames.height) == (size, size) {
        &ep.frames
    } else {
        resized = ep.frames.resized(size).ok_or(TrainError::FrameSize {
            width: ep.frames.width,
            height: ep.frames.height,
            expected: size,
        })?;
        &resized
    };
    let features = EpisodeFeatures::encode(encoder, frames, device, 8).map_err(|e| match e {
        AgentError::MissingDepth { channels } => TrainError::DataWithoutDepth {
            episode: ep.meta.id.clone(),
            channels,
        },
        other => other.into(),
    })?;
    let phrase = target_phrase(&ep.meta.target.category, &ep.meta.target.description);
    Ok(Demo::expert(
        &ep.meta.id,
        tokenizer.encode(&ep.meta.instruction)?,
        &ep.meta.poses,
        ep.meta.target.position,
        features,
        sample,
    )?
    .with_phrase(phrase))
}

/// Whether `layout`'s episodes can be flown in the built-in world at all
/// (evaluation on its splits): only this workspace's episodes.
pub(crate) fn flies_in_world(layout: DatasetLayout) -> bool {
    layout == DatasetLayout::Episodes
}

#[cfg(test)]
mod tests {
    use super::*;
    use forefly_metrics::Split;

    #[test]
    fn plans_hold_out_the_tail_and_keep_one_to_train() {
        assert_eq!(
            DataPlan::new(6, 4, 2),
            DataPlan {
                train: vec![0, 1, 2, 3],
                holdout: vec![4, 5]
            }
        );
        // One episode: trained on, nothing held out.
        assert_eq!(
            DataPlan::new(1, 200, 50),
            DataPlan {
                train: vec![0],
                holdout: vec![]
            }
        );
        // Fewer than asked: the tail held out, the rest trained on.
        let p = DataPlan::new(10, 200, 50);
        assert_eq!((p.train.len(), p.holdout), (1, (1..10).collect::<Vec<_>>()));
        // More than asked: the middle is unused.
        let p = DataPlan::new(10, 3, 2);
        assert_eq!((p.train, p.holdout), (vec![0, 1, 2], vec![8, 9]));
    }

    #[test]
    fn world_ids_map_back_to_their_episodes_and_others_do_not() {
        let mut worlds = WorldCache::new(PlannerConfig::default());
        let spec = worlds
            .episode(Split::Seen, forefly_sim::Purpose::Train, 3)
            .expect("episode")
            .1;
        let specs = world_specs(&[spec.id.as_str()]).expect("in world");
        assert_eq!(specs[0].id, spec.id);
        assert_eq!(specs[0].route_poses().len(), spec.route_poses().len());
        assert!(world_specs(&["ModularPark-traj_0001"]).is_none());
        assert!(world_specs(&[spec.id.as_str(), "seen-0003-x"]).is_none());
    }

    #[test]
    fn evaluation_episodes_are_named_first_first() {
        let train = ["seen-0003-7", "seen-0004-999999", "ModularPark-traj_0001"];
        assert_eq!(first_evaluation_episode(train), None);
        let mixed = [
            "seen-0003-7",
            "unseen_object-0012-3000045",
            "seen-0001-1000002",
        ];
        assert_eq!(
            first_evaluation_episode(mixed),
            Some(("unseen_object-0012-3000045", Split::UnseenObject))
        );
        assert_eq!(
            first_evaluation_episode(["seen-0001-1000002"]),
            Some(("seen-0001-1000002", Split::Seen))
        );
    }
}
