//! English instructions from a route and its world that describe the route
//! flown: the opening leg (which way it leaves the start heading; "along the
//! street" only when it runs along one),
//! a landmark passed on it and a river crossing, each real turn with its
//! direction and what really marks it (a landmark, the park, the river, a
//! street crossing, or else the length of the leg before it), and the target
//! with its attributes and surroundings. Deterministic from the episode's seed.
//!
//! "Take off, turn left and fly along the street past the tall grey tower,
//! turn left at the park, go right after about 60 metres and cross the
//! river, and find the red car next to the river."

use nalgebra::{Point2, Point3};

use crate::city::{City, Landmark};
use crate::rng::Rng;
use crate::semantic::SemanticClass;

/// Turns sharper than this (degrees) are described.
const TURN_DEG: f64 = 35.0;

fn salience(class: SemanticClass) -> u8 {
    match class {
        SemanticClass::Tower => 5,
        SemanticClass::Statue => 4,
        SemanticClass::Bus => 3,
        SemanticClass::Kiosk => 2,
        SemanticClass::Tent => 2,
        _ => 1,
    }
}

fn dist_to_segment(p: Point2<f64>, a: Point2<f64>, b: Point2<f64>) -> f64 {
    let ab = b - a;
    let t = if ab.norm_squared() > 0.0 {
        ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + ab * t)).norm()
}

/// The most salient landmark (not the target, nor one of its description)
/// within `radius_m` of `at`, nearest first among equals.
fn landmark_near(
    city: &City,
    target: usize,
    radius_m: f64,
    dist: impl Fn(Point2<f64>) -> f64,
) -> Option<&Landmark> {
    let named = &city.landmarks[target];
    city.landmarks
        .iter()
        .filter(|l| l.id != target && !l.same_description(named))
        .map(|l| (l, dist(l.position.xy())))
        .filter(|(_, d)| *d < radius_m)
        .max_by(|(a, da), (b, db)| {
            salience(a.class)
                .cmp(&salience(b.class))
                .then(db.total_cmp(da))
        })
        .map(|(l, _)| l)
}

/// Where a turn at `at` is, as the phrase after "turn left": what really
/// stands there (a landmark, the park, the river, a street crossing), or,
/// where nothing marks it, how far the leg before it runs (`leg_m`, metres).
fn place_of_turn(city: &City, target: usize, at: Point2<f64>, leg_m: f64, rng: &mut Rng) -> String {
    if let Some(l) = landmark_near(city, target, 22.0, |p| (p - at).norm())
        && (salience(l.class) >= 2 || rng.chance(0.5))
    {
        return format!("at the {}", l.description());
    }
    let near_park = city.parks.iter().any(|p| {
        let dx = (p[0] - at.x).max(at.x - p[2]).max(0.0);
        let dy = (p[1] - at.y).max(at.y - p[3]).max(0.0);
        dx.hypot(dy) < 15.0
    });
    if near_park {
        "at the park".to_owned()
    } else if city.distance_to_river(at.x, at.y) < 20.0 {
        "at the river".to_owned()
    } else if city.near_intersection(at.x, at.y) {
        rng.pick(&["at the intersection", "at the crossroads"])
            .to_string()
    } else {
        format!(
            "after about {} metres",
            ((leg_m / 10.0).round() * 10.0).max(10.0)
        )
    }
}

/// Whether the segment `a -> b` flies over the river (at least 15 m of it
/// above the water band).
fn crosses_river(city: &City, a: Point2<f64>, b: Point2<f64>) -> bool {
    let n = ((b - a).norm() / 1.0).ceil().max(1.0) as usize;
    let step = (b - a).norm() / n as f64;
    let wet = (0..n)
        .filter(|&k| {
            let p = a + (b - a) * ((k as f64 + 0.5) / n as f64);
            city.distance_to_river(p.x, p.y) == 0.0
        })
        .count();
    wet as f64 * step >= 15.0
}

/// Whether the segment `a -> b` runs along one street (within 10 degrees
/// of its axis, both ends on it).
fn along_street(city: &City, a: Point2<f64>, b: Point2<f64>) -> bool {
    let d = b - a;
    let axis = d.x.abs().max(d.y.abs()) / d.norm().max(1e-9);
    axis >= 10f64.to_radians().cos() && city.on_street(a.x, a.y) && city.on_street(b.x, b.y)
}

fn relation(city: &City, target: &Landmark, rng: &mut Rng) -> String {
    let tower = city
        .landmarks
        .iter()
        .filter(|l| l.class == SemanticClass::Tower && l.id != target.id)
        .find(|l| (l.position.xy() - target.position.xy()).norm() < 40.0);
    let mut options: Vec<String> = Vec::new();
    if target.near_river {
        options.push("next to the river".into());
    }
    if target.region == SemanticClass::Grass {
        options.push("in the park".into());
    }
    if let Some(t) = tower {
        options.push(format!("near the {}", t.description()));
    }
    if options.is_empty() {
        options.push(match target.region {
            SemanticClass::Street => rng
                .pick(&["on the street", "by the road", "parked on the street"])
                .to_string(),
            _ => "nearby".into(),
        });
    }
    rng.pick(&options).clone()
}

/// The horizontal polyline of a route's corners (points closer than 1 m
/// merged) and its turns sharper than [`TURN_DEG`]: `(left, where)`.
fn polyline(corners: &[Point3<f64>]) -> Vec<Point2<f64>> {
    let mut xy: Vec<Point2<f64>> = Vec::new();
    for c in corners {
        let p = c.xy();
        if xy.last().is_none_or(|q| (p - *q).norm() > 1.0) {
            xy.push(p);
        }
    }
    xy
}

fn turns(xy: &[Point2<f64>]) -> Vec<(bool, Point2<f64>)> {
    let mut out = Vec::new();
    for w in xy.windows(3) {
        let (a, b) = (w[1] - w[0], w[2] - w[1]);
        let cos = a.dot(&b) / (a.norm() * b.norm());
        if cos.clamp(-1.0, 1.0).acos().to_degrees() >= TURN_DEG {
            out.push((a.perp(&b) > 0.0, w[1]));
        }
    }
    out
}

/// How the opening leg leaves the start heading: straight on, a turn to a
/// side, or back the way the UAV faces from (quarters of 90 degrees).
fn opening_turn(xy: &[Point2<f64>], start_yaw_rad: f64) -> Option<&'static str> {
    let d = xy.get(1)? - xy.first()?;
    let rel = (d.y.atan2(d.x) - start_yaw_rad + std::f64::consts::PI)
        .rem_euclid(std::f64::consts::TAU)
        - std::f64::consts::PI;
    let deg = rel.to_degrees();
    Some(if deg.abs() <= 45.0 {
        "ahead"
    } else if deg.abs() >= 135.0 {
        "around"
    } else if deg > 0.0 {
        "left"
    } else {
        "right"
    })
}

/// The instruction for a route given by its corner points (`corners[0]` the
/// start), towards `target`, for a UAV that starts facing `start_yaw_rad`
/// (radians, counter-clockwise from `x`): the opening clause says which way
/// the first leg leaves that heading ("follow the street ahead", "turn left
/// and follow the street"), as TravelUAV's instructions say where the target
/// lies relative to the UAV.
pub fn instruction(
    city: &City,
    corners: &[Point3<f64>],
    target: &Landmark,
    start_yaw_rad: f64,
    seed: u64,
) -> String {
    let mut rng = Rng::derive(seed, 7);
    let xy = polyline(corners);
    let turns = turns(&xy);
    // The legs between the described turns (the start, each turn, the end).
    let mut stops: Vec<Point2<f64>> = xy.first().copied().into_iter().collect();
    stops.extend(turns.iter().map(|t| t.1));
    stops.extend(xy.last().copied());
    let first_street = stops.len() >= 2 && along_street(city, stops[0], stops[1]);
    let (lift, go) = *if first_street {
        rng.pick(&[
            ("Take off", "fly along the street"),
            ("Take off", "follow the street"),
            ("Rise up", "head down the street"),
        ])
    } else {
        rng.pick(&[
            ("Take off", "fly"),
            ("Lift off", "fly"),
            ("Rise up", "head out"),
        ])
    };
    let mut s = match opening_turn(&xy, start_yaw_rad) {
        Some("ahead") | None => format!("{lift} and {go} ahead"),
        Some(side) => format!("{lift}, turn {side} and {go}"),
    };
    if stops.len() >= 2 {
        let (a, b) = (stops[0], stops[1]);
        if let Some(l) = landmark_near(city, target.id, 20.0, |p| dist_to_segment(p, a, b))
            && salience(l.class) >= 2
        {
            s.push_str(&format!(" past the {}", l.description()));
        }
        if crosses_river(city, a, b) {
            s.push_str(" across the river");
        }
    }
    let shown = turns.len().min(4);
    for (k, (left, at)) in turns.iter().take(shown).enumerate() {
        let dir = if *left { "left" } else { "right" };
        let leg_m = (stops[k + 1] - stops[k]).norm();
        let place = place_of_turn(city, target.id, *at, leg_m, &mut rng);
        let lead = if k == 0 {
            ", "
        } else {
            rng.pick(&[", then ", ", ", ", after that "])
        };
        let verb = rng.pick(&[
            "turn {dir} {place}",
            "make a {dir} turn {place}",
            "go {dir} {place}",
        ]);
        s.push_str(lead);
        s.push_str(&verb.replace("{dir}", dir).replace("{place}", &place));
        if crosses_river(city, stops[k + 1], stops[k + 2]) {
            s.push_str(" and cross the river");
        }
    }
    if turns.len() > shown {
        s.push_str(", keep following the route");
    }
    if turns.is_empty() {
        let tail: &str = rng.pick::<&str>(&[" and keep going straight", " without turning"]);
        s.push_str(tail);
    }
    let rel = relation(city, target, &mut rng);
    let find = rng.pick(&["and find", "and look for", "and stop at"]);
    s.push_str(&format!(", {find} the {} {rel}.", target.description()));
    s
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use super::*;
    use forefly_metrics::Split;

    use crate::episode::{Purpose, World, find_episode};
    use crate::planner::{Expert, PlannerConfig};

    #[test]
    fn instructions_name_what_is_really_at_each_turn() {
        let mut worlds = std::collections::HashMap::new();
        let (mut crossings, mut metres, mut checked) = (0, 0, 0);
        let mut openings = std::collections::BTreeSet::new();
        for k in 0..40 {
            let (world, spec) = find_episode(Split::Seen, Purpose::Train, k, |split, seed| {
                Ok(worlds
                    .entry(seed)
                    .or_insert_with(|| {
                        Arc::new(
                            World::for_split(split, seed, &PlannerConfig::default())
                                .expect("world"),
                        )
                    })
                    .clone())
            })
            .expect("episode");
            let city = &world.city;
            let goal = spec.gt_path.last().expect("route");
            let expert = Expert::new(city, &world.occupancy, goal, &world.planner).expect("expert");
            let xy = polyline(&expert.corners(&spec.start.position).expect("corners"));
            let shown: Vec<_> = turns(&xy).into_iter().take(4).collect();
            let text = &spec.instruction;
            // Street crossings are named only where the route turns at one.
            let named = text.matches("intersection").count() + text.matches("crossroads").count();
            let real = shown
                .iter()
                .filter(|(_, at)| city.near_intersection(at.x, at.y))
                .count();
            assert!(named <= real, "{text}: {named} named, {real} at crossings");
            crossings += named;
            metres += text.matches(" metres").count();
            // "along the street" only where the first leg runs along one.
            if text.contains("the street") && !text.contains("on the street") {
                let end = shown.first().map_or(xy[xy.len() - 1], |t| t.1);
                assert!(along_street(city, xy[0], end), "{text}");
            }
            // The opening says which way the first leg leaves the start
            // heading, and that is where the route's first leg goes.
            let d = xy[1] - xy[0];
            let (sn, cs) = spec.start.yaw_rad.sin_cos();
            let (ahead, left) = (cs * d.x + sn * d.y, -sn * d.x + cs * d.y);
            let head = text.split(" and ").next().expect("text");
            let said = match head.split_once(", turn ") {
                Some((_, side)) => side,
                None => {
                    let opening = text.split(',').next().expect("text");
                    assert!(opening.contains(" ahead"), "{text}");
                    "ahead"
                }
            };
            let want = if ahead >= left.abs() {
                "ahead"
            } else if -ahead >= left.abs() {
                "around"
            } else if left > 0.0 {
                "left"
            } else {
                "right"
            };
            assert_eq!(
                said, want,
                "{text}: first leg {d:?}, yaw {}",
                spec.start.yaw_rad
            );
            openings.insert(said.to_owned());
            checked += 1;
        }
        assert_eq!(checked, 40);
        assert_eq!(openings.len(), 4, "{openings:?}");
        assert!(
            crossings > 0 && metres > 0,
            "{crossings} crossings, {metres} leg lengths"
        );
    }
}
