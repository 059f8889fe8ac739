//! The city's geometry in a bounding-volume hierarchy (parry's `Bvh`): ray
//! casts for the cameras and swept-sphere tests for collisions.

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use parry3d_f64::bounding_volume::Aabb;
use parry3d_f64::partitioning::{Bvh, BvhBuildStrategy};
use parry3d_f64::query::{self, Ray, RayCast};
use parry3d_f64::shape::{Ball, Capsule, Cuboid, Cylinder, Shape};

use crate::city::{City, Solid};

/// A shape in parry form with its pose.
#[derive(Debug, Clone)]
enum Prim {
    Cuboid(Cuboid),
    Cylinder(Cylinder),
    Ball(Ball),
}

impl Prim {
    fn shape(&self) -> &dyn Shape {
        match self {
            Prim::Cuboid(s) => s,
            Prim::Cylinder(s) => s,
            Prim::Ball(s) => s,
        }
    }
}

/// A ray hit: object index (`None` for the ground), distance (metres),
/// surface normal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Index into [`City::objects`], or `None` for the ground plane.
    pub object: Option<usize>,
    /// Distance along the (unit) ray, metres.
    pub distance_m: f64,
    /// Unit surface normal at the hit.
    pub normal: Vector3<f64>,
}

/// The geometry of a city, ready for queries.
#[derive(Debug, Clone)]
pub struct Scene {
    prims: Vec<(Prim, Isometry3<f64>)>,
    aabbs: Vec<Aabb>,
    bvh: Bvh,
}

impl Scene {
    /// Builds the BVH over every object of `city`.
    pub fn new(city: &City) -> Self {
        // parry cylinders stand along y; ours stand along z.
        let upright =
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2);
        let prims: Vec<(Prim, Isometry3<f64>)> = city
            .objects
            .iter()
            .map(|o| {
                let t = o.centre.coords;
                match o.solid {
                    Solid::Box { half } => (
                        Prim::Cuboid(Cuboid::new(half)),
                        Isometry3::translation(t.x, t.y, t.z),
                    ),
                    Solid::Cylinder {
                        radius,
                        half_height,
                    } => (
                        Prim::Cylinder(Cylinder::new(half_height, radius)),
                        Isometry3::from_parts(t.into(), upright),
                    ),
                    Solid::Ball { radius } => (
                        Prim::Ball(Ball::new(radius)),
                        Isometry3::translation(t.x, t.y, t.z),
                    ),
                }
            })
            .collect();
        let aabbs: Vec<Aabb> = prims
            .iter()
            .map(|(p, iso)| p.shape().compute_aabb(iso))
            .collect();
        let bvh = Bvh::from_leaves(BvhBuildStrategy::Binned, &aabbs);
        Self { prims, aabbs, bvh }
    }

    /// The nearest hit along the unit direction `dir` from `origin` within
    /// `max_m` metres, objects and ground plane together.
    pub fn cast_ray(&self, origin: &Point3<f64>, dir: &Vector3<f64>, max_m: f64) -> Option<Hit> {
        let ray = Ray::new(*origin, *dir);
        let ground = (dir.z < -1e-9)
            .then(|| -origin.z / dir.z)
            .filter(|&t| t >= 0.0 && t <= max_m);
        let limit = ground.unwrap_or(max_m);
        let best = if self.prims.is_empty() {
            None
        } else {
            self.bvh.cast_ray(&ray, limit, |leaf, best| {
                let (p, iso) = &self.prims[leaf as usize];
                match p {
                    Prim::Cuboid(s) => s.cast_ray(iso, &ray, best, true),
                    Prim::Cylinder(s) => s.cast_ray(iso, &ray, best, true),
                    Prim::Ball(s) => s.cast_ray(iso, &ray, best, true),
                }
            })
        };
        match best {
            Some((leaf, t)) if ground.is_none_or(|g| t < g) => {
                let (p, iso) = &self.prims[leaf as usize];
                let normal = p
                    .shape()
                    .cast_ray_and_get_normal(iso, &ray, t + 1e-6, true)
                    .map_or(-*dir, |i| i.normal);
                Some(Hit {
                    object: Some(leaf as usize),
                    distance_m: t,
                    normal,
                })
            }
            _ => ground.map(|t| Hit {
                object: None,
                distance_m: t,
                normal: Vector3::z(),
            }),
        }
    }

    /// Whether a sphere of `radius_m` swept from `from` to `to` touches any
    /// object or the ground.
    pub fn sweep_hits(&self, from: &Point3<f64>, to: &Point3<f64>, radius_m: f64) -> bool {
        if from.z.min(to.z) - radius_m <= 0.0 {
            return true;
        }
        let r = Vector3::repeat(radius_m);
        let swept = Aabb::new(from.inf(to) - r, from.sup(to) + r);
        let capsule = Capsule::new(*from, *to, radius_m);
        let identity = Isometry3::identity();
        self.bvh.intersect_aabb(&swept).any(|leaf| {
            let (p, iso) = &self.prims[leaf as usize];
            self.aabbs[leaf as usize].intersects_aabb(&swept)
                && query::intersection_test(&identity, &capsule, iso, p.shape()).unwrap_or(true)
        })
    }

    /// Whether a sphere of `radius_m` at `p` touches anything.
    pub fn point_hits(&self, p: &Point3<f64>, radius_m: f64) -> bool {
        self.sweep_hits(p, p, radius_m)
    }

    /// The objects whose bounding boxes overlap `aabb`.
    pub fn objects_in<'a>(&'a self, aabb: &'a Aabb) -> impl Iterator<Item = usize> + 'a {
        self.bvh.intersect_aabb(aabb).map(|l| l as usize)
    }
}

trait AabbExt {
    fn intersects_aabb(&self, other: &Aabb) -> bool;
}

impl AabbExt for Aabb {
    fn intersects_aabb(&self, other: &Aabb) -> bool {
        (0..3).all(|i| self.mins[i] <= other.maxs[i] && other.mins[i] <= self.maxs[i])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::city::{CityConfig, Object};
    use crate::semantic::SemanticClass;

    fn one_box() -> City {
        let mut city = City::generate(0, &CityConfig::default()).expect("valid");
        city.objects = vec![Object {
            solid: Solid::Box {
                half: Vector3::new(5.0, 5.0, 10.0),
            },
            centre: Point3::new(50.0, 0.0, 10.0),
            class: SemanticClass::Building,
            rgb: [1, 2, 3],
            landmark: None,
        }];
        city
    }

    #[test]
    fn rays_hit_boxes_ground_and_sky() {
        let s = Scene::new(&one_box());
        let o = Point3::new(0.0, 0.0, 5.0);
        let h = s.cast_ray(&o, &Vector3::x(), 200.0).expect("hits the box");
        assert_eq!(h.object, Some(0));
        assert!((h.distance_m - 45.0).abs() < 1e-9);
        assert!((h.normal - Vector3::new(-1.0, 0.0, 0.0)).norm() < 1e-9);
        let h = s
            .cast_ray(&o, &-Vector3::z(), 200.0)
            .expect("hits the ground");
        assert_eq!(h.object, None);
        assert!((h.distance_m - 5.0).abs() < 1e-12);
        assert!(s.cast_ray(&o, &Vector3::z(), 200.0).is_none());
    }

    #[test]
    fn swept_sphere_collisions() {
        let s = Scene::new(&one_box());
        let a = Point3::new(30.0, 0.0, 5.0);
        assert!(s.sweep_hits(&a, &Point3::new(60.0, 0.0, 5.0), 1.0));
        assert!(!s.sweep_hits(&a, &Point3::new(43.5, 0.0, 5.0), 1.0));
        assert!(s.sweep_hits(&a, &Point3::new(44.5, 0.0, 5.0), 1.0));
        // Over the roof (20 m) with clearance.
        assert!(!s.sweep_hits(
            &Point3::new(30.0, 0.0, 25.0),
            &Point3::new(70.0, 0.0, 25.0),
            1.0
        ));
        assert!(s.point_hits(&Point3::new(0.0, 0.0, 0.5), 1.0), "ground");
    }
}
