//! Worlds, splits and episode sampling.
//!
//! # Splits
//! - `seen`: maps generated from the training seeds `0..32` with the grid
//!   layout; targets are cars, buses and tents. Training episodes use indices
//!   `k < 1_000_000`, `seen` evaluation episodes start at `1_000_000`, so they
//!   are new routes in known maps.
//! - `unseen_map`: held-out seeds `1000..1008` with the irregular layout
//!   (varied block sizes and street widths, the river running north-south);
//!   targets as in training.
//! - `unseen_object`: the training maps, but targets are statues and kiosks,
//!   which appear in training worlds as landmarks and are never targets there.
//!
//! An episode starts on a street at 5 m altitude, 80 to 320 m (horizontally)
//! from its target, with a distractor of the target (same class or same
//! colour, `distractors.rs`) within 10 m of the line between them; its
//! target is named uniquely by its description within 150 m; its ground
//! truth is the expert's route, checked collision-free, ending within 15 m
//! of the target.

use nalgebra::{Point3, Vector3};

use forefly_metrics::Split;

use crate::city::{City, CityConfig};
use crate::distractors::{on_the_way, targetable};
use crate::error::{Result, SimError};
use crate::instruction::instruction;
use crate::kinematics::{Pose, heading_after};
use crate::planner::{Expert, Occupancy, PlannerConfig, resample};
use crate::rng::Rng;
use crate::scene::Scene;
use crate::semantic::{HELD_OUT_TARGETS, SemanticClass, TRAIN_TARGETS};

/// Training map seeds (`seen`, `unseen_object`).
pub const SEEN_MAP_SEEDS: std::ops::Range<u64> = 0..32;
/// Held-out map seeds (`unseen_map`).
pub const UNSEEN_MAP_SEEDS: std::ops::Range<u64> = 1000..1008;
/// Altitude every episode starts at, metres (on a street).
pub const START_ALTITUDE_M: f64 = 5.0;
/// First episode index of `seen` evaluation episodes.
pub const SEEN_EVAL_OFFSET: usize = 1_000_000;

/// What an episode set is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Purpose {
    /// Training demonstrations (`seen` maps, training targets).
    Train,
    /// Evaluation episodes of a split.
    Eval,
}

/// A city with its geometry and cruise-plane occupancy.
#[derive(Debug, Clone)]
pub struct World {
    /// The city.
    pub city: City,
    /// Its BVH.
    pub scene: Scene,
    /// Its occupancy at the planner's cruise altitude.
    pub occupancy: Occupancy,
    /// The planner parameters the occupancy was built for.
    pub planner: PlannerConfig,
}

impl World {
    /// Generates the world of `map_seed` with `config`.
    pub fn new(map_seed: u64, config: &CityConfig, planner: &PlannerConfig) -> Result<Self> {
        let city = City::generate(map_seed, config)?;
        let scene = Scene::new(&city);
        let occupancy = Occupancy::new(&city, planner);
        Ok(Self {
            city,
            scene,
            occupancy,
            planner: *planner,
        })
    }

    /// The world of a split's map (layout chosen by the split).
    pub fn for_split(split: Split, map_seed: u64, planner: &PlannerConfig) -> Result<Self> {
        Self::new(map_seed, &city_config(split), planner)
    }
}

/// The layout of a split's maps.
pub fn city_config(split: Split) -> CityConfig {
    match split {
        Split::UnseenMap => CityConfig::irregular(),
        Split::Seen | Split::UnseenObject => CityConfig::default(),
    }
}

/// The target categories of a split.
pub fn target_classes(split: Split) -> &'static [SemanticClass] {
    match split {
        Split::UnseenObject => &HELD_OUT_TARGETS,
        Split::Seen | Split::UnseenMap => &TRAIN_TARGETS,
    }
}

/// Episodes per stream: each (split, purpose) stream holds the positions
/// `k < EPISODES_PER_STREAM`, so the streams' episode indices never meet
/// (training `0..1_000_000`, `seen` evaluation `1_000_000..2_000_000`,
/// `unseen_map` `2_000_000..`, `unseen_object` `3_000_000..`).
pub const EPISODES_PER_STREAM: usize = SEEN_EVAL_OFFSET;

/// `(map seed, episode index)` of the `k`-th episode of a split; a `k` past
/// [`EPISODES_PER_STREAM`] is refused (it would reach another stream's
/// episodes: a training demonstration that is an evaluation episode), and
/// so is a training episode of `unseen_map` or `unseen_object` (their
/// episodes are evaluation episodes whatever the purpose asked).
pub fn episode_slot(split: Split, purpose: Purpose, k: usize) -> Result<(u64, usize)> {
    if k >= EPISODES_PER_STREAM {
        return Err(SimError::EpisodeOutOfRange {
            split: split.to_string(),
            purpose: match purpose {
                Purpose::Train => "train",
                Purpose::Eval => "eval",
            },
            k,
            limit: EPISODES_PER_STREAM,
        });
    }
    let maps = match split {
        Split::UnseenMap => UNSEEN_MAP_SEEDS,
        _ => SEEN_MAP_SEEDS,
    };
    let n = (maps.end - maps.start) as usize;
    let map = maps.start + (k % n) as u64;
    let index = match (split, purpose) {
        (Split::Seen, Purpose::Train) => k,
        (Split::Seen, Purpose::Eval) => SEEN_EVAL_OFFSET + k,
        (Split::UnseenMap, Purpose::Eval) => 2 * EPISODES_PER_STREAM + k,
        (Split::UnseenObject, Purpose::Eval) => 3 * EPISODES_PER_STREAM + k,
        (Split::UnseenMap | Split::UnseenObject, Purpose::Train) => {
            return Err(SimError::NoTrainingStream {
                split: split.to_string(),
            });
        }
    };
    Ok((map, index))
}

/// The `k`-th episode of a split: sampled in the slot's map, or, when that
/// map cannot host it (no target of the split's categories, say), in the next
/// maps in turn. Deterministic. `world` supplies (and may cache) the worlds.
pub fn find_episode(
    split: Split,
    purpose: Purpose,
    k: usize,
    mut world: impl FnMut(Split, u64) -> Result<std::sync::Arc<World>>,
) -> Result<(std::sync::Arc<World>, EpisodeSpec)> {
    let maps = match split {
        Split::UnseenMap => UNSEEN_MAP_SEEDS,
        _ => SEEN_MAP_SEEDS,
    };
    let n = (maps.end - maps.start) as usize;
    let (_, index) = episode_slot(split, purpose, k)?;
    let mut last = None;
    for j in 0..n {
        let map = maps.start + ((k + j) % n) as u64;
        let w = world(split, map)?;
        match sample_episode(&w, split, index) {
            Ok(spec) => return Ok((w, spec)),
            Err(e) => last = Some(e),
        }
    }
    Err(last.unwrap_or(SimError::NoEpisode {
        map_seed: maps.start,
        split: split.to_string(),
        tries: 0,
    }))
}

/// The id of the episode `index` of a split's map: `<split>-<map seed,
/// at least 4 digits>-<index>`, e.g. `seen-0003-1000002`.
pub fn episode_id(split: Split, map_seed: u64, index: usize) -> String {
    format!("{}-{map_seed:04}-{index}", split.as_str())
}

/// `(split, map seed, index)` of an id [`episode_id`] wrote; `None` for ids
/// of other worlds.
pub fn parse_episode_id(id: &str) -> Option<(Split, u64, usize)> {
    let mut parts = id.rsplitn(3, '-');
    let index = parts.next()?.parse().ok()?;
    let seed = parts.next()?.parse().ok()?;
    let split = Split::from_name(parts.next()?)?;
    Some((split, seed, index))
}

/// The target of an episode.
#[derive(Debug, Clone, PartialEq)]
pub struct TargetSpec {
    /// Landmark id in the city.
    pub landmark: usize,
    /// Centre of the target object, metres (success is measured to it).
    pub position: Point3<f64>,
    /// `"red car"`.
    pub description: String,
    /// Its category.
    pub category: SemanticClass,
}

/// One navigation episode.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeSpec {
    /// `"seen-0003-1000004"`: split, map seed, episode index.
    pub id: String,
    /// Split.
    pub split: Split,
    /// Map seed.
    pub map_seed: u64,
    /// Episode index within the split's sampling stream.
    pub index: usize,
    /// Start pose.
    pub start: Pose,
    /// The target.
    pub target: TargetSpec,
    /// The instruction.
    pub instruction: String,
    /// The expert's route from the start, resampled (metres).
    pub gt_path: Vec<Point3<f64>>,
}

impl EpisodeSpec {
    /// Poses along the ground-truth route, the yaw following the horizontal
    /// motion as the simulator's kinematics turn it ([`heading_after`]).
    pub fn route_poses(&self) -> Vec<Pose> {
        let mut yaw = self.start.yaw_rad;
        let mut out = Vec::with_capacity(self.gt_path.len());
        for (t, p) in self.gt_path.iter().enumerate() {
            if t > 0 {
                yaw = heading_after(yaw, &(p - self.gt_path[t - 1]));
            }
            out.push(Pose {
                position: *p,
                yaw_rad: yaw,
            });
        }
        out
    }
}

/// Samples episode `index` of `split` in `world` (deterministic).
pub fn sample_episode(world: &World, split: Split, index: usize) -> Result<EpisodeSpec> {
    let city = &world.city;
    let cfg = &world.planner;
    let mut rng = Rng::derive(city.seed, 0xE915_0000 ^ index as u64);
    let classes = target_classes(split);
    let targets: Vec<usize> = city
        .landmarks
        .iter()
        .filter(|l| classes.contains(&l.class) && targetable(city, l))
        .map(|l| l.id)
        .collect();
    let tries = 60;
    if targets.is_empty() {
        return Err(SimError::NoEpisode {
            map_seed: city.seed,
            split: split.to_string(),
            tries: 0,
        });
    }
    let streets: Vec<(bool, f64, f64)> = city
        .x_streets
        .iter()
        .map(|s| (true, s.centre, s.width))
        .chain(city.y_streets.iter().map(|s| (false, s.centre, s.width)))
        .collect();
    for _ in 0..tries {
        let lm = &city.landmarks[*rng.pick(&targets)];
        let centre = lm.position + Vector3::new(0.0, 0.0, lm.height_m / 2.0);
        let &(ns, c, w) = rng.pick(&streets);
        let along = rng.range(0.0, city.config.size_m);
        let side = rng.range(-(w / 2.0 - 3.0), w / 2.0 - 3.0);
        let (x, y) = if ns {
            (c + side, along)
        } else {
            (along, c + side)
        };
        let start = Point3::new(x, y, START_ALTITUDE_M);
        let d = (start.xy() - lm.position.xy()).norm();
        if !(80.0..=320.0).contains(&d)
            || on_the_way(city, lm, start.xy()).is_none()
            || world.scene.point_hits(&start, 1.5)
        {
            continue;
        }
        let hover = lm.position + Vector3::new(0.0, 0.0, cfg.final_altitude_m);
        let Ok(expert) = Expert::new(city, &world.occupancy, &hover, cfg) else {
            continue;
        };
        if (expert.goal() - centre).norm() > 15.0 {
            continue;
        }
        let Ok(corners) = expert.corners(&start) else {
            continue;
        };
        let gt_path = resample(&corners, cfg.step_m);
        if gt_path
            .windows(2)
            .any(|s| world.scene.sweep_hits(&s[0], &s[1], 1.0))
        {
            continue;
        }
        let yaw_rad = f64::from(rng.below(4) as u32) * std::f64::consts::FRAC_PI_2;
        let instruction = instruction(
            city,
            &corners,
            lm,
            yaw_rad,
            city.seed ^ ((index as u64) << 8),
        );
        return Ok(EpisodeSpec {
            id: episode_id(split, city.seed, index),
            split,
            map_seed: city.seed,
            index,
            start: Pose {
                position: start,
                yaw_rad,
            },
            target: TargetSpec {
                landmark: lm.id,
                position: centre,
                description: lm.description(),
                category: lm.class,
            },
            instruction,
            gt_path,
        });
    }
    Err(SimError::NoEpisode {
        map_seed: city.seed,
        split: split.to_string(),
        tries,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const STREAMS: [(Split, Purpose); 4] = [
        (Split::Seen, Purpose::Train),
        (Split::Seen, Purpose::Eval),
        (Split::UnseenMap, Purpose::Eval),
        (Split::UnseenObject, Purpose::Eval),
    ];

    /// Every (split, purpose) pair, those without a stream included.
    const PAIRS: [(Split, Purpose); 6] = [
        (Split::Seen, Purpose::Train),
        (Split::Seen, Purpose::Eval),
        (Split::UnseenMap, Purpose::Train),
        (Split::UnseenMap, Purpose::Eval),
        (Split::UnseenObject, Purpose::Train),
        (Split::UnseenObject, Purpose::Eval),
    ];

    #[test]
    fn held_out_splits_have_no_training_episodes() {
        for split in [Split::UnseenMap, Split::UnseenObject] {
            for k in [0, 7, 999_999] {
                let e = episode_slot(split, Purpose::Train, k).expect_err("no training stream");
                assert!(
                    matches!(&e, SimError::NoTrainingStream { split: s } if *s == split.to_string())
                );
                assert!(e.to_string().contains(split.as_str()), "{e}");
            }
        }
    }

    #[test]
    fn streams_end_where_the_next_begins() {
        assert_eq!(
            episode_slot(Split::Seen, Purpose::Train, 0).expect("slot"),
            (0, 0)
        );
        assert_eq!(
            episode_slot(Split::Seen, Purpose::Train, 999_999).expect("slot"),
            (999_999 % 32, 999_999)
        );
        assert_eq!(
            episode_slot(Split::Seen, Purpose::Eval, 0).expect("slot"),
            (0, 1_000_000)
        );
        assert_eq!(
            episode_slot(Split::UnseenMap, Purpose::Eval, 9).expect("slot"),
            (1001, 2_000_009)
        );
        for (split, purpose) in STREAMS {
            for k in [EPISODES_PER_STREAM, usize::MAX] {
                let e = episode_slot(split, purpose, k).expect_err("past the stream");
                assert!(
                    matches!(e, SimError::EpisodeOutOfRange { k: got, limit: 1_000_000, .. } if got == k)
                );
            }
        }
        let msg = episode_slot(Split::Seen, Purpose::Train, 1_000_000)
            .expect_err("past")
            .to_string();
        assert!(
            msg.contains("seen") && msg.contains("train") && msg.contains("1000000"),
            "{msg}"
        );
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]

        /// Over the whole `usize` range and every (split, purpose) pair: two
        /// different pairs never give the same episode index, so no training
        /// demonstration is an evaluation episode whatever the seed, split
        /// or position; a pair without a stream gives none at all.
        #[test]
        fn streams_never_share_an_episode(a in any::<usize>(), b in any::<usize>(),
                                          small_a in 0usize..2_000_000, small_b in 0usize..2_000_000,
                                          i in 0usize..6, j in 0usize..6) {
            for (ka, kb) in [(a, b), (small_a, small_b), (a, small_b)] {
                let (sa, pa) = PAIRS[i];
                let (sb, pb) = PAIRS[j];
                if let (Ok(x), Ok(y)) = (episode_slot(sa, pa, ka), episode_slot(sb, pb, kb)) {
                    if i != j {
                        prop_assert_ne!(x.1, y.1);
                    }
                    prop_assert!(x.1 < 4 * EPISODES_PER_STREAM);
                }
                let has_stream = STREAMS.contains(&(sa, pa));
                prop_assert_eq!(episode_slot(sa, pa, ka).is_ok(), has_stream && ka < EPISODES_PER_STREAM);
            }
        }
    }

    #[test]
    fn episode_ids_read_back() {
        assert_eq!(episode_id(Split::UnseenMap, 1003, 7), "unseen_map-1003-7");
        assert_eq!(episode_id(Split::Seen, 3, 1_000_002), "seen-0003-1000002");
        assert_eq!(
            parse_episode_id("unseen_object-0012-45"),
            Some((Split::UnseenObject, 12, 45))
        );
        for bad in [
            "",
            "seen",
            "seen-12",
            "mars-0001-2",
            "seen-x-2",
            "seen-0001-y",
        ] {
            assert_eq!(parse_episode_id(bad), None, "{bad}");
        }
    }

    #[test]
    fn route_poses_turn_with_horizontal_motion_only() {
        let mut cache = crate::WorldCache::default();
        let (_, spec) = cache
            .episode(Split::Seen, Purpose::Eval, 0)
            .expect("episode");
        let poses = spec.route_poses();
        assert_eq!(poses.len(), spec.gt_path.len());
        assert_eq!(poses[0].yaw_rad, spec.start.yaw_rad);
        for (t, w) in spec.gt_path.windows(2).enumerate() {
            let d = w[1] - w[0];
            let want = if d.xy().norm() > crate::HEADING_MIN_MOTION_M {
                d.y.atan2(d.x)
            } else {
                poses[t].yaw_rad
            };
            assert_eq!(poses[t + 1].yaw_rad, want, "step {}", t + 1);
        }
    }
}
