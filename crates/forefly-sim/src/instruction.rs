//! English instructions from a route and its world: the opening leg and a
//! landmark passed on it, each real turn with its direction and what marks it
//! (a landmark, the park, the river or an intersection), and the target with
//! its attributes and surroundings. Deterministic from the episode's seed.
//!
//! "Take off and fly along the street past the tall grey tower, turn left at
//! the park, and find the red car next to the river."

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

/// The most salient landmark (not the target) within `radius_m` of `at`,
/// nearest first among equals.
fn landmark_near(
    city: &City,
    target: usize,
    radius_m: f64,
    dist: impl Fn(Point2<f64>) -> f64,
) -> Option<&Landmark> {
    city.landmarks
        .iter()
        .filter(|l| l.id != target)
        .map(|l| (l, dist(l.position.xy())))
        .filter(|(_, d)| *d < radius_m)
        .max_by(|(a, da), (b, db)| {
            salience(a.class)
                .cmp(&salience(b.class))
                .then(db.total_cmp(da))
        })
        .map(|(l, _)| l)
}

fn place_of_turn(city: &City, target: usize, at: Point2<f64>, rng: &mut Rng) -> String {
    if let Some(l) = landmark_near(city, target, 22.0, |p| (p - at).norm())
        && (salience(l.class) >= 2 || rng.chance(0.5))
    {
        return format!("the {}", l.description());
    }
    let near_park = city.parks.iter().any(|p| {
        let dx = (p[0] - at.x).max(at.x - p[2]).max(0.0);
        let dy = (p[1] - at.y).max(at.y - p[3]).max(0.0);
        dx.hypot(dy) < 15.0
    });
    if near_park {
        "the park".to_owned()
    } else if city.distance_to_river(at.x, at.y) < 20.0 {
        "the river".to_owned()
    } else {
        rng.pick(&[
            "the intersection",
            "the next intersection",
            "the crossroads",
        ])
        .to_string()
    }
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

/// The instruction for a route given by its corner points (`corners[0]` the
/// start), towards `target`.
pub fn instruction(city: &City, corners: &[Point3<f64>], target: &Landmark, seed: u64) -> String {
    let mut rng = Rng::derive(seed, 7);
    // Horizontal polyline of the cruise part.
    let mut xy: Vec<Point2<f64>> = Vec::new();
    for c in corners {
        let p = c.xy();
        if xy.last().is_none_or(|q| (p - *q).norm() > 1.0) {
            xy.push(p);
        }
    }
    let mut turns: Vec<(bool, Point2<f64>)> = Vec::new();
    for w in xy.windows(3) {
        let (a, b) = (w[1] - w[0], w[2] - w[1]);
        let cos = a.dot(&b) / (a.norm() * b.norm());
        if cos.clamp(-1.0, 1.0).acos().to_degrees() >= TURN_DEG {
            turns.push((a.perp(&b) > 0.0, w[1]));
        }
    }
    let mut s = rng
        .pick(&[
            "Take off and fly along the street",
            "Take off, then follow the street",
            "Rise up and head down the street",
            "Lift off and fly ahead",
        ])
        .to_string();
    if xy.len() >= 2 {
        let (a, b) = (xy[0], turns.first().map_or(xy[xy.len() - 1], |t| t.1));
        if let Some(l) = landmark_near(city, target.id, 20.0, |p| dist_to_segment(p, a, b))
            && salience(l.class) >= 2
        {
            s.push_str(&format!(" past the {}", l.description()));
        }
    }
    let shown = turns.len().min(4);
    for (k, (left, at)) in turns.iter().take(shown).enumerate() {
        let dir = if *left { "left" } else { "right" };
        let place = place_of_turn(city, target.id, *at, &mut rng);
        let lead = if k == 0 {
            ", "
        } else {
            rng.pick(&[", then ", ", ", ", after that "])
        };
        let verb = rng.pick(&[
            "turn {dir} at {place}",
            "make a {dir} turn at {place}",
            "go {dir} at {place}",
        ]);
        s.push_str(lead);
        s.push_str(&verb.replace("{dir}", dir).replace("{place}", &place));
    }
    if turns.len() > shown {
        s.push_str(", keep following the streets");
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
