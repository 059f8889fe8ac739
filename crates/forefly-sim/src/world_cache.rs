//! One cache of generated worlds, shared by everything that samples episodes.

use std::collections::HashMap;
use std::sync::Arc;

use forefly_metrics::Split;

use crate::episode::{EpisodeSpec, Purpose, World, find_episode};
use crate::error::Result;
use crate::planner::PlannerConfig;

/// Worlds generated on first use, then shared: one per map seed and layout
/// (a world depends on its seed, on [`crate::city_config`] of its split, which
/// only tells `unseen_map` apart, and on the planner this cache was made with).
#[derive(Debug, Clone, Default)]
pub struct WorldCache {
    planner: PlannerConfig,
    worlds: HashMap<(u64, bool), Arc<World>>,
}

impl WorldCache {
    /// An empty cache whose worlds use `planner`.
    pub fn new(planner: PlannerConfig) -> Self {
        Self {
            planner,
            worlds: HashMap::new(),
        }
    }

    /// The planner the worlds are built for.
    pub fn planner(&self) -> &PlannerConfig {
        &self.planner
    }

    /// The world of a split's map.
    pub fn world(&mut self, split: Split, map_seed: u64) -> Result<Arc<World>> {
        let key = (map_seed, split == Split::UnseenMap);
        if let Some(w) = self.worlds.get(&key) {
            return Ok(Arc::clone(w));
        }
        let w = Arc::new(World::for_split(split, map_seed, &self.planner)?);
        self.worlds.insert(key, Arc::clone(&w));
        Ok(w)
    }

    /// The `k`-th episode of a split ([`find_episode`]) and its world.
    pub fn episode(
        &mut self,
        split: Split,
        purpose: Purpose,
        k: usize,
    ) -> Result<(Arc<World>, EpisodeSpec)> {
        find_episode(split, purpose, k, |s, m| self.world(s, m))
    }

    /// The first `n` episodes of a split, in order.
    pub fn episodes(
        &mut self,
        split: Split,
        purpose: Purpose,
        n: usize,
    ) -> Result<Vec<EpisodeSpec>> {
        (0..n)
            .map(|k| self.episode(split, purpose, k).map(|(_, spec)| spec))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cached_world_is_the_generated_one_and_layouts_stay_apart() {
        let mut cache = WorldCache::default();
        let a = cache.world(Split::Seen, 3).expect("world");
        let b = cache.world(Split::UnseenObject, 3).expect("world");
        assert!(Arc::ptr_eq(&a, &b), "seen and unseen_object share a layout");
        let c = cache.world(Split::UnseenMap, 3).expect("world");
        assert!(!Arc::ptr_eq(&a, &c), "unseen_map has its own layout");
        let fresh =
            World::for_split(Split::UnseenMap, 3, &PlannerConfig::default()).expect("world");
        assert_eq!(c.city.objects.len(), fresh.city.objects.len());
        let (_, spec) = cache
            .episode(Split::Seen, Purpose::Eval, 1)
            .expect("episode");
        let (_, again) = find_episode(Split::Seen, Purpose::Eval, 1, |s, m| {
            World::for_split(s, m, &PlannerConfig::default()).map(Arc::new)
        })
        .expect("episode");
        assert_eq!(spec, again);
    }
}
