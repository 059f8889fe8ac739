//! Distractors: around every landmark that can be a target, objects it can
//! be mistaken for, so that an agent must read its instruction's words and
//! find them in its views to land at the right one.
//!
//! Each such landmark gets [`PER_LANDMARK`] distractors 32 to 58 m from it
//! horizontally (outside the 20 m success radius, inside the area a
//! searching agent flies over): half share its class in another colour,
//! half its colour in another class. Neither "the first object", "the first
//! object of that colour" nor "the first of that class" is then the target;
//! the episode sampler ([`crate::sample_episode`]) adds the last condition,
//! a distractor near the start-to-target line between the two, and keeps
//! only targets that the instruction's description names uniquely around
//! them. Distractors are landmarks like any other (rendered, collidable, in
//! the semantic labels), marked [`crate::Landmark::distractor_of`], and
//! never targets. Those of a training-target class (car, bus, tent) are of
//! training-target classes only, so training never teaches the agent to
//! pass over statues and kiosks, the `unseen_object` targets.

use std::f64::consts::TAU;

use nalgebra::{Point2, Point3};

use crate::city::{City, Landmark, Object, Solid};
use crate::rng::Rng;
use crate::semantic::{PALETTE, SemanticClass, TRAIN_TARGETS};

/// Distractors placed around each landmark that can be a target.
pub const PER_LANDMARK: usize = 4;
/// Nearest a distractor stands to its landmark, metres (horizontally).
pub const DISTRACTOR_MIN_M: f64 = 32.0;
/// Farthest a distractor stands from its landmark, metres (horizontally).
pub const DISTRACTOR_MAX_M: f64 = 58.0;
/// Free space kept around a distractor's footprint, metres.
const CLEARANCE_M: f64 = 2.0;
/// Positions tried per distractor before it is given up.
const TRIES: usize = 32;

/// The classes a target can be, in any split.
pub(crate) const TARGETABLE: [SemanticClass; 5] = [
    SemanticClass::Car,
    SemanticClass::Bus,
    SemanticClass::Tent,
    SemanticClass::Statue,
    SemanticClass::Kiosk,
];

/// Whether `d` can be mistaken for `target` by one attribute: it shares its
/// class or its colour, but not both.
pub fn confusable(target: &Landmark, d: &Landmark) -> bool {
    (d.class == target.class) != (d.colour == target.colour)
}

/// Whether `d` stands where a distractor of `target` does: 30 to 60 m from
/// it horizontally (the bounds of the world's rule, with a margin inside).
pub fn in_distractor_ring(target: &Landmark, d: &Landmark) -> bool {
    let r = (d.position.xy() - target.position.xy()).norm();
    (30.0..=60.0).contains(&r)
}

/// Landmarks within this distance of a target (metres, horizontally) must
/// not share its description for it to be a target.
pub const UNIQUE_WITHIN_M: f64 = 150.0;
/// A distractor "on the way" lies within this distance of the
/// start-to-target line (metres, horizontally), between the two.
pub const ON_THE_WAY_M: f64 = 10.0;

/// Whether `target` can be a target: not a distractor itself, with
/// confusable landmarks of both kinds in its ring (one of its class, one
/// of its colour) and no landmark of the same description within
/// [`UNIQUE_WITHIN_M`], so that the instruction names it uniquely.
pub fn targetable(city: &City, target: &Landmark) -> bool {
    if target.distractor_of.is_some() {
        return false;
    }
    let near = |d: &&Landmark| {
        d.id != target.id && (d.position.xy() - target.position.xy()).norm() < UNIQUE_WITHIN_M
    };
    let mut nearby = city.landmarks.iter().filter(near);
    let (mut class, mut colour) = (false, false);
    for d in nearby.by_ref() {
        if d.same_description(target) {
            return false;
        }
        if confusable(target, d) && in_distractor_ring(target, d) {
            class |= d.class == target.class;
            colour |= d.colour == target.colour;
        }
    }
    class && colour
}

/// The confusable landmark of `target`'s ring nearest the start-to-target
/// line from `start` (metres), if one lies within [`ON_THE_WAY_M`] of it
/// and between the two.
pub fn on_the_way<'a>(
    city: &'a City,
    target: &Landmark,
    start: Point2<f64>,
) -> Option<&'a Landmark> {
    let t = target.position.xy();
    let line = t - start;
    let len2 = line.norm_squared().max(1e-9);
    city.landmarks
        .iter()
        .filter(|d| d.id != target.id && confusable(target, d) && in_distractor_ring(target, d))
        .filter_map(|d| {
            let v = d.position.xy() - start;
            let along = v.dot(&line) / len2;
            let off = (v - line * along).norm();
            (along > 0.0 && along < 1.0 && off <= ON_THE_WAY_M).then_some((d, off))
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(d, _)| d)
}

/// The horizontal footprint `[x0, y0, x1, y1]` of an object, metres.
fn footprint(o: &Object) -> [f64; 4] {
    let (hx, hy) = match o.solid {
        Solid::Box { half } => (half.x, half.y),
        Solid::Cylinder { radius, .. } | Solid::Ball { radius } => (radius, radius),
    };
    [
        o.centre.x - hx,
        o.centre.y - hy,
        o.centre.x + hx,
        o.centre.y + hy,
    ]
}

impl City {
    /// Whether a distractor of horizontal radius `radius_m` can stand at
    /// `p`: on dry ground inside the city, clear of every object by
    /// [`CLEARANCE_M`].
    fn free_for(&self, p: Point2<f64>, radius_m: f64) -> bool {
        let size = self.config.size_m;
        let r = radius_m + CLEARANCE_M;
        if p.x < r || p.y < r || p.x > size - r || p.y > size - r {
            return false;
        }
        if self.distance_to_river(p.x, p.y) < r {
            return false;
        }
        self.objects.iter().all(|o| {
            let f = footprint(o);
            p.x + r < f[0] || p.x - r > f[2] || p.y + r < f[1] || p.y - r > f[3]
        })
    }

    /// Places [`PER_LANDMARK`] distractors around every landmark of a
    /// [`TARGETABLE`] class (see the module docs); deterministic from `rng`.
    pub(crate) fn place_distractors(&mut self, rng: &mut Rng) {
        let hosts: Vec<usize> = self
            .landmarks
            .iter()
            .filter(|l| TARGETABLE.contains(&l.class))
            .map(|l| l.id)
            .collect();
        for host in hosts {
            let (class, colour, at) = {
                let l = &self.landmarks[host];
                (l.class, l.colour, l.position)
            };
            let classes: Vec<SemanticClass> = if TRAIN_TARGETS.contains(&class) {
                TRAIN_TARGETS.to_vec()
            } else {
                TARGETABLE.to_vec()
            };
            let others: Vec<SemanticClass> = classes.into_iter().filter(|c| *c != class).collect();
            let colours: Vec<_> = PALETTE.iter().filter(|c| **c != colour).copied().collect();
            for k in 0..PER_LANDMARK {
                let (c, rgb) = if k % 2 == 0 {
                    (class, *rng.pick(&colours))
                } else {
                    (*rng.pick(&others), colour)
                };
                // Half the largest extent: a bus is 11 m long.
                let radius = if c == SemanticClass::Bus { 5.5 } else { 3.3 };
                for _ in 0..TRIES {
                    let a = rng.range(0.0, TAU);
                    let r = rng.range(DISTRACTOR_MIN_M, DISTRACTOR_MAX_M);
                    let p = Point2::new(at.x + r * a.cos(), at.y + r * a.sin());
                    if self.free_for(p, radius) {
                        let north_south = rng.chance(0.5);
                        let id = self.landmark_object(
                            c,
                            rgb,
                            Point3::new(p.x, p.y, 0.0),
                            north_south,
                            rng,
                        );
                        self.landmarks[id].distractor_of = Some(host);
                        break;
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::city::CityConfig;

    #[test]
    fn every_targetable_landmark_has_distractors_of_both_kinds() {
        for (seed, config) in [(0, CityConfig::default()), (1000, CityConfig::irregular())] {
            let city = City::generate(seed, &config).expect("valid");
            let mut hosts = 0;
            for host in city
                .landmarks
                .iter()
                .filter(|l| l.distractor_of.is_none() && TARGETABLE.contains(&l.class))
            {
                hosts += 1;
                let mine: Vec<&Landmark> = city
                    .landmarks
                    .iter()
                    .filter(|d| d.distractor_of == Some(host.id))
                    .collect();
                assert!(
                    mine.len() >= 2,
                    "landmark {}: {} distractors",
                    host.id,
                    mine.len()
                );
                for d in &mine {
                    assert!(
                        confusable(host, d),
                        "{} beside {}",
                        d.description(),
                        host.description()
                    );
                    assert!(in_distractor_ring(host, d));
                    assert!(
                        !TRAIN_TARGETS.contains(&host.class) || TRAIN_TARGETS.contains(&d.class),
                        "a {} beside a training target",
                        d.class.noun()
                    );
                }
                assert!(mine.iter().any(|d| d.class == host.class));
                assert!(mine.iter().any(|d| d.colour == host.colour));
                // Real objects: each distractor has geometry of its own.
                for d in mine {
                    assert!(city.objects.iter().any(|o| o.landmark == Some(d.id)));
                }
            }
            assert!(hosts > 10, "{hosts} targetable landmarks in map {seed}");
        }
    }

    #[test]
    fn distractors_come_after_the_citys_own_landmarks() {
        // Distractors draw from their own stream and come last: every object
        // of the city before them keeps its place.
        let city = City::generate(5, &CityConfig::default()).expect("valid");
        let first = city
            .landmarks
            .iter()
            .position(|l| l.distractor_of.is_some())
            .expect("distractors");
        assert!(
            city.landmarks[first..]
                .iter()
                .all(|l| l.distractor_of.is_some())
        );
        assert!(
            city.landmarks[..first]
                .iter()
                .all(|l| l.distractor_of.is_none())
        );
    }
}
