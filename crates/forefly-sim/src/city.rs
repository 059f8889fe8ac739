//! Procedural city generation from a seed: streets and blocks, buildings of
//! varied footprint and height (5 to 120 m), a river with bridges, parks with
//! trees, and landmark objects with a class, a colour and a size.
//!
//! World frame: metres, `z` up, the city spans `[0, size_m]^2`, the ground is
//! the plane `z = 0`.

use nalgebra::{Point3, Vector3};

use crate::error::{Result, SimError};
use crate::rng::Rng;
use crate::semantic::{NamedColour, PALETTE, SemanticClass};

/// The street pattern.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    /// Regular blocks, a river running east-west (training maps).
    Grid,
    /// Blocks of varied size, streets of varied width, a river running
    /// north-south (held-out maps).
    Irregular,
}

/// City generation parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CityConfig {
    /// Side of the square city, metres.
    pub size_m: f64,
    /// Mean block side, metres.
    pub block_m: f64,
    /// Mean street width, metres.
    pub street_m: f64,
    /// Share of blocks that are parks.
    pub park_fraction: f64,
    /// Street pattern.
    pub layout: Layout,
}

impl Default for CityConfig {
    fn default() -> Self {
        Self {
            size_m: 420.0,
            block_m: 64.0,
            street_m: 16.0,
            park_fraction: 0.2,
            layout: Layout::Grid,
        }
    }
}

impl CityConfig {
    /// The held-out layout used for `unseen_map`.
    pub fn irregular() -> Self {
        Self {
            layout: Layout::Irregular,
            block_m: 72.0,
            street_m: 18.0,
            park_fraction: 0.25,
            ..Self::default()
        }
    }

    fn validate(&self) -> Result<()> {
        let bad = |field, value: f64, reason| SimError::InvalidConfig {
            field,
            value: value.to_string(),
            reason,
        };
        if !(self.size_m.is_finite() && self.size_m >= 100.0 && self.size_m <= 5000.0) {
            return Err(bad("size_m", self.size_m, "must be in [100, 5000]"));
        }
        if !(self.block_m.is_finite() && self.block_m >= 30.0 && self.block_m <= self.size_m / 2.0)
        {
            return Err(bad("block_m", self.block_m, "must be in [30, size_m / 2]"));
        }
        if !(self.street_m.is_finite() && self.street_m >= 8.0 && self.street_m < self.block_m) {
            return Err(bad("street_m", self.street_m, "must be in [8, block_m)"));
        }
        if !(0.0..=1.0).contains(&self.park_fraction) {
            return Err(bad(
                "park_fraction",
                self.park_fraction,
                "must be in [0, 1]",
            ));
        }
        Ok(())
    }
}

/// A solid primitive, placed upright at a world position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Solid {
    /// Axis-aligned box with half extents (metres), centred at `centre`.
    Box {
        /// Half extents, metres.
        half: Vector3<f64>,
    },
    /// Vertical cylinder.
    Cylinder {
        /// Radius, metres.
        radius: f64,
        /// Half height, metres.
        half_height: f64,
    },
    /// Sphere.
    Ball {
        /// Radius, metres.
        radius: f64,
    },
}

/// One piece of geometry.
#[derive(Debug, Clone, PartialEq)]
pub struct Object {
    /// Its shape.
    pub solid: Solid,
    /// Centre of the shape, metres.
    pub centre: Point3<f64>,
    /// Semantic class.
    pub class: SemanticClass,
    /// Surface colour.
    pub rgb: [u8; 3],
    /// The landmark it belongs to, if any.
    pub landmark: Option<usize>,
}

impl Object {
    /// Height of the top of the object above the ground, metres.
    pub fn top_m(&self) -> f64 {
        self.centre.z
            + match self.solid {
                Solid::Box { half } => half.z,
                Solid::Cylinder { half_height, .. } => half_height,
                Solid::Ball { radius } => radius,
            }
    }
}

/// A landmark: a named, coloured object that instructions can mention.
#[derive(Debug, Clone, PartialEq)]
pub struct Landmark {
    /// Index in [`City::landmarks`].
    pub id: usize,
    /// Its class.
    pub class: SemanticClass,
    /// Its colour.
    pub colour: NamedColour,
    /// Centre of its footprint on the ground, metres.
    pub position: Point3<f64>,
    /// Largest extent, metres.
    pub size_m: f64,
    /// Height, metres.
    pub height_m: f64,
    /// What the ground around it is (street, park, ...).
    pub region: SemanticClass,
    /// Whether it lies within 25 m of the river.
    pub near_river: bool,
    /// The landmark it was placed around as a distractor (never a target
    /// itself: [`crate::targetable`]), `None` for the city's own landmarks.
    pub distractor_of: Option<usize>,
}

impl Landmark {
    /// `"red car"`, `"tall grey tower"`.
    pub fn description(&self) -> String {
        format!(
            "{}{} {}",
            self.size_word(),
            self.colour.name,
            self.class.noun()
        )
    }

    /// Whether `other` has the same [`Landmark::description`] (without
    /// building the strings).
    pub fn same_description(&self, other: &Landmark) -> bool {
        self.class == other.class
            && self.colour == other.colour
            && self.size_word() == other.size_word()
    }

    /// The size word of the description (`"tall "`, `"large "` or none).
    fn size_word(&self) -> &'static str {
        match self.class {
            SemanticClass::Tower if self.height_m > 70.0 => "tall ",
            SemanticClass::Statue if self.height_m > 6.5 => "large ",
            SemanticClass::Tent if self.size_m > 5.0 => "large ",
            _ => "",
        }
    }
}

/// A street line: centre coordinate and width, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Street {
    pub(crate) centre: f64,
    pub(crate) width: f64,
}

/// A generated city.
#[derive(Debug, Clone)]
pub struct City {
    /// The seed it was generated from.
    pub seed: u64,
    /// Its parameters.
    pub config: CityConfig,
    /// All geometry.
    pub objects: Vec<Object>,
    /// All landmarks.
    pub landmarks: Vec<Landmark>,
    /// Streets running north-south (constant x), sorted.
    pub(crate) x_streets: Vec<Street>,
    /// Streets running east-west (constant y), sorted.
    pub(crate) y_streets: Vec<Street>,
    /// Parks as `[x0, y0, x1, y1]`.
    pub(crate) parks: Vec<[f64; 4]>,
    /// The river band: along y (`[y0, y1]`, Grid) or along x (Irregular).
    pub(crate) river: (bool, f64, f64),
}

fn streets(rng: &mut Rng, cfg: &CityConfig) -> Vec<Street> {
    let mut out = vec![Street {
        centre: 0.0,
        width: cfg.street_m,
    }];
    let mut c = 0.0;
    loop {
        let block = match cfg.layout {
            Layout::Grid => cfg.block_m,
            Layout::Irregular => cfg.block_m * rng.range(0.7, 1.35),
        };
        let width = match cfg.layout {
            Layout::Grid => cfg.street_m,
            Layout::Irregular => cfg.street_m * rng.range(0.75, 1.3),
        };
        c += block + width;
        if c > cfg.size_m - cfg.block_m * 0.5 {
            break;
        }
        out.push(Street { centre: c, width });
    }
    out.push(Street {
        centre: cfg.size_m,
        width: cfg.street_m,
    });
    out
}

impl City {
    /// Generates the city of `seed`.
    pub fn generate(seed: u64, config: &CityConfig) -> Result<Self> {
        config.validate()?;
        let mut rng = Rng::derive(seed, 1);
        let x_streets = streets(&mut rng, config);
        let y_streets = streets(&mut rng, config);
        let mut city = City {
            seed,
            config: *config,
            objects: Vec::new(),
            landmarks: Vec::new(),
            x_streets,
            y_streets,
            parks: Vec::new(),
            river: (true, 0.0, 0.0),
        };
        // The river replaces one interior row (Grid) or column (Irregular) of blocks.
        let along_x = config.layout == Layout::Grid;
        let lines = if along_x {
            &city.y_streets
        } else {
            &city.x_streets
        };
        let k = 1 + rng.below(lines.len().saturating_sub(3).max(1));
        let (a, b) = (lines[k], lines[k + 1]);
        city.river = (
            along_x,
            a.centre + a.width / 2.0 + 4.0,
            b.centre - b.width / 2.0 - 4.0,
        );

        let xs = city.x_streets.clone();
        let ys = city.y_streets.clone();
        for wx in xs.windows(2) {
            for wy in ys.windows(2) {
                let block = [
                    wx[0].centre + wx[0].width / 2.0,
                    wy[0].centre + wy[0].width / 2.0,
                    wx[1].centre - wx[1].width / 2.0,
                    wy[1].centre - wy[1].width / 2.0,
                ];
                let mid = if along_x {
                    (block[1] + block[3]) / 2.0
                } else {
                    (block[0] + block[2]) / 2.0
                };
                if mid > city.river.1 && mid < city.river.2 {
                    continue; // water block
                }
                if rng.chance(config.park_fraction) {
                    city.parks.push(block);
                    city.fill_park(&mut rng, block);
                } else {
                    city.fill_buildings(&mut rng, block);
                }
            }
        }
        city.place_vehicles(&mut rng);
        // Their own stream: the city without them is the city of before.
        city.place_distractors(&mut Rng::derive(seed, 2));
        Ok(city)
    }

    pub(crate) fn add(
        &mut self,
        solid: Solid,
        centre: Point3<f64>,
        class: SemanticClass,
        rgb: [u8; 3],
        landmark: Option<usize>,
    ) {
        self.objects.push(Object {
            solid,
            centre,
            class,
            rgb,
            landmark,
        });
    }

    pub(crate) fn add_landmark(
        &mut self,
        class: SemanticClass,
        colour: NamedColour,
        position: Point3<f64>,
        size_m: f64,
        height_m: f64,
    ) -> usize {
        let id = self.landmarks.len();
        let region = self.ground_class(position.x, position.y);
        let near_river = self.distance_to_river(position.x, position.y) < 25.0;
        self.landmarks.push(Landmark {
            id,
            class,
            colour,
            position,
            size_m,
            height_m,
            region,
            near_river,
            distractor_of: None,
        });
        id
    }

    fn fill_buildings(&mut self, rng: &mut Rng, b: [f64; 4]) {
        let (w, h) = (b[2] - b[0], b[3] - b[1]);
        let nx = if w > 45.0 { 1 + rng.below(2) } else { 1 };
        let ny = if h > 45.0 { 1 + rng.below(2) } else { 1 };
        for i in 0..nx {
            for j in 0..ny {
                let lot = [
                    b[0] + w * i as f64 / nx as f64,
                    b[1] + h * j as f64 / ny as f64,
                    b[0] + w * (i + 1) as f64 / nx as f64,
                    b[1] + h * (j + 1) as f64 / ny as f64,
                ];
                let inset = rng.range(2.0, 5.0);
                let (lw, lh) = (lot[2] - lot[0] - 2.0 * inset, lot[3] - lot[1] - 2.0 * inset);
                if lw < 6.0 || lh < 6.0 {
                    continue;
                }
                let cx = (lot[0] + lot[2]) / 2.0;
                let cy = (lot[1] + lot[3]) / 2.0;
                if rng.chance(0.07) {
                    // A tower: a landmark of its own.
                    let radius = rng.range(4.0, 6.5).min(lw / 2.0).min(lh / 2.0);
                    let height = rng.range(45.0, 95.0);
                    let colour = *rng.pick(&PALETTE);
                    let id = self.add_landmark(
                        SemanticClass::Tower,
                        colour,
                        Point3::new(cx, cy, 0.0),
                        2.0 * radius,
                        height,
                    );
                    self.add(
                        Solid::Cylinder {
                            radius,
                            half_height: height / 2.0,
                        },
                        Point3::new(cx, cy, height / 2.0),
                        SemanticClass::Tower,
                        colour.rgb,
                        Some(id),
                    );
                    continue;
                }
                let fw = lw * rng.range(0.6, 1.0);
                let fh = lh * rng.range(0.6, 1.0);
                let height = 5.0 + 115.0 * rng.unit().powf(2.2);
                let tint = rng.range(0.75, 1.1);
                let base = SemanticClass::Building.base_colour();
                let rgb = base.map(|c| (f64::from(c) * tint).clamp(0.0, 255.0) as u8);
                self.add(
                    Solid::Box {
                        half: Vector3::new(fw / 2.0, fh / 2.0, height / 2.0),
                    },
                    Point3::new(cx, cy, height / 2.0),
                    SemanticClass::Building,
                    rgb,
                    None,
                );
            }
        }
    }

    fn fill_park(&mut self, rng: &mut Rng, b: [f64; 4]) {
        let area = (b[2] - b[0]) * (b[3] - b[1]);
        let trees = (area / 260.0) as usize;
        let centre = Point3::new((b[0] + b[2]) / 2.0, (b[1] + b[3]) / 2.0, 0.0);
        // One landmark at the park centre, clear of trees; the kinds take
        // turns so a city with three parks has all three.
        let kinds = [
            SemanticClass::Statue,
            SemanticClass::Tent,
            SemanticClass::Kiosk,
        ];
        let class = kinds[(self.parks.len() + (self.seed % 3) as usize) % 3];
        let colour = *rng.pick(&PALETTE);
        self.landmark_object(class, colour, centre, true, rng);
        for _ in 0..trees {
            let x = rng.range(b[0] + 3.0, b[2] - 3.0);
            let y = rng.range(b[1] + 3.0, b[3] - 3.0);
            if (x - centre.x).hypot(y - centre.y) < 9.0 {
                continue;
            }
            let trunk = rng.range(3.0, 5.0);
            let crown = rng.range(2.2, 3.5);
            self.add(
                Solid::Cylinder {
                    radius: 0.4,
                    half_height: trunk / 2.0,
                },
                Point3::new(x, y, trunk / 2.0),
                SemanticClass::Tree,
                [95, 70, 45],
                None,
            );
            self.add(
                Solid::Ball { radius: crown },
                Point3::new(x, y, trunk + crown * 0.8),
                SemanticClass::Tree,
                SemanticClass::Tree.base_colour(),
                None,
            );
        }
    }

    fn place_vehicles(&mut self, rng: &mut Rng) {
        let size = self.config.size_m;
        let lines: Vec<(bool, Street)> = self
            .x_streets
            .iter()
            .map(|s| (true, *s))
            .chain(self.y_streets.iter().map(|s| (false, *s)))
            .collect();
        for (north_south, street) in lines {
            if street.centre <= 0.0 || street.centre >= size {
                continue;
            }
            let n = 1 + rng.below(3);
            for _ in 0..n {
                let along = rng.range(20.0, size - 20.0);
                let side = if rng.chance(0.5) { 1.0 } else { -1.0 };
                let offset = street.centre + side * (street.width / 2.0 - 2.2);
                let (x, y) = if north_south {
                    (offset, along)
                } else {
                    (along, offset)
                };
                if self.near_intersection(x, y) || self.ground_class(x, y) == SemanticClass::Water {
                    continue;
                }
                let class = if rng.chance(0.25) {
                    SemanticClass::Bus
                } else {
                    SemanticClass::Car
                };
                let colour = *rng.pick(&PALETTE);
                self.landmark_object(class, colour, Point3::new(x, y, 0.0), north_south, rng);
            }
        }
    }

    /// Adds a landmark of `class` and `colour` standing on the ground at
    /// `at` (metres), with its geometry: a car (5.2 x 2.4 x 2 m) or a bus
    /// (11 x 2.6 x 3.2 m) along `y` when `north_south`, else along `x`; a
    /// statue (a 5-8 m column under a 1.6 m ball), a tent (4-6.5 m square,
    /// 3 m high) or, for any other class, a kiosk (3.5 m cube); the sizes
    /// drawn from `rng`. Returns the landmark's id.
    pub(crate) fn landmark_object(
        &mut self,
        class: SemanticClass,
        colour: NamedColour,
        at: Point3<f64>,
        north_south: bool,
        rng: &mut Rng,
    ) -> usize {
        let up = |h: f64| at + Vector3::new(0.0, 0.0, h);
        match class {
            SemanticClass::Car | SemanticClass::Bus => {
                let (len, wid, hgt) = if class == SemanticClass::Bus {
                    (11.0, 2.6, 3.2)
                } else {
                    (5.2, 2.4, 2.0)
                };
                let half = if north_south {
                    Vector3::new(wid / 2.0, len / 2.0, hgt / 2.0)
                } else {
                    Vector3::new(len / 2.0, wid / 2.0, hgt / 2.0)
                };
                let id = self.add_landmark(class, colour, at, len, hgt);
                self.add(
                    Solid::Box { half },
                    up(hgt / 2.0),
                    class,
                    colour.rgb,
                    Some(id),
                );
                id
            }
            SemanticClass::Statue => {
                let h = rng.range(5.0, 8.0);
                let id = self.add_landmark(class, colour, at, 3.0, h + 1.6);
                let column = Solid::Cylinder {
                    radius: 1.4,
                    half_height: h / 2.0,
                };
                self.add(column, up(h / 2.0), class, colour.rgb, Some(id));
                let ball = Solid::Ball { radius: 1.6 };
                self.add(ball, up(h + 0.8), class, colour.rgb, Some(id));
                id
            }
            SemanticClass::Tent => {
                let s = rng.range(4.0, 6.5);
                let id = self.add_landmark(class, colour, at, s, 3.0);
                let half = Vector3::new(s / 2.0, s / 2.0, 1.5);
                self.add(Solid::Box { half }, up(1.5), class, colour.rgb, Some(id));
                id
            }
            _ => {
                let id = self.add_landmark(class, colour, at, 3.5, 3.5);
                let half = Vector3::new(1.75, 1.75, 1.75);
                self.add(Solid::Box { half }, up(1.75), class, colour.rgb, Some(id));
                id
            }
        }
    }

    /// Whether `(x, y)` lies where a north-south and an east-west street
    /// cross (within 6 m of both).
    pub(crate) fn near_intersection(&self, x: f64, y: f64) -> bool {
        let near = |v: f64, lines: &[Street]| {
            lines
                .iter()
                .any(|s| (v - s.centre).abs() < s.width / 2.0 + 6.0)
        };
        near(x, &self.x_streets) && near(y, &self.y_streets)
    }

    pub(crate) fn on_street(&self, x: f64, y: f64) -> bool {
        let on =
            |v: f64, lines: &[Street]| lines.iter().any(|s| (v - s.centre).abs() <= s.width / 2.0);
        on(x, &self.x_streets) || on(y, &self.y_streets)
    }

    /// Distance from `(x, y)` to the river band, metres (0 inside).
    pub fn distance_to_river(&self, x: f64, y: f64) -> f64 {
        let (along_x, a, b) = self.river;
        let v = if along_x { y } else { x };
        if v < a {
            a - v
        } else if v > b {
            v - b
        } else {
            0.0
        }
    }

    /// What the ground at `(x, y)` is: street (bridges included), water,
    /// park lawn or sidewalk; lawn outside the city.
    pub fn ground_class(&self, x: f64, y: f64) -> SemanticClass {
        let size = self.config.size_m;
        if x < -self.config.street_m
            || y < -self.config.street_m
            || x > size + self.config.street_m
            || y > size + self.config.street_m
        {
            return SemanticClass::Grass;
        }
        if self.on_street(x, y) {
            return SemanticClass::Street;
        }
        if self.distance_to_river(x, y) == 0.0 {
            return SemanticClass::Water;
        }
        if self
            .parks
            .iter()
            .any(|p| x >= p[0] && x <= p[2] && y >= p[1] && y <= p[3])
        {
            return SemanticClass::Grass;
        }
        SemanticClass::Sidewalk
    }

    /// Whether the point lies on a street and not on the river (a valid start).
    pub fn is_street(&self, x: f64, y: f64) -> bool {
        self.on_street(x, y)
    }

    /// Landmarks of one class.
    pub fn landmarks_of(&self, class: SemanticClass) -> impl Iterator<Item = &Landmark> {
        self.landmarks.iter().filter(move |l| l.class == class)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deterministic_and_varied() {
        let a = City::generate(3, &CityConfig::default()).expect("valid");
        let b = City::generate(3, &CityConfig::default()).expect("valid");
        let c = City::generate(4, &CityConfig::default()).expect("valid");
        assert_eq!(a.objects, b.objects);
        assert_ne!(a.objects, c.objects);
        let heights: Vec<f64> = a
            .objects
            .iter()
            .filter(|o| o.class == SemanticClass::Building)
            .map(Object::top_m)
            .collect();
        assert!(heights.iter().all(|&h| (5.0..=120.0).contains(&h)));
        assert!(heights.len() > 20, "{} buildings", heights.len());
        assert!(a.landmarks.len() > 10);
        assert!(a.objects.iter().any(|o| o.class == SemanticClass::Tree));
    }

    #[test]
    fn ground_classes_cover_streets_water_and_parks() {
        let city = City::generate(1, &CityConfig::default()).expect("valid");
        assert_eq!(
            city.ground_class(city.x_streets[1].centre, 5.0),
            SemanticClass::Street
        );
        let (_, a, b) = city.river;
        assert_eq!(
            city.ground_class(city.x_streets[1].centre + 20.0, (a + b) / 2.0),
            SemanticClass::Water
        );
        let p = city.parks.first().expect("a park");
        assert_eq!(
            city.ground_class((p[0] + p[2]) / 2.0, (p[1] + p[3]) / 2.0),
            SemanticClass::Grass
        );
    }

    #[test]
    fn rejects_bad_configs() {
        let cfg = CityConfig {
            street_m: 100.0,
            ..CityConfig::default()
        };
        assert!(matches!(
            City::generate(0, &cfg),
            Err(SimError::InvalidConfig {
                field: "street_m",
                ..
            })
        ));
    }
}
