//! The city's geometry in a bounding-volume hierarchy (parry's `Bvh`): ray
//! casts for the cameras and swept-sphere tests for collisions.

use std::cell::Cell;

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use parry3d_f64::bounding_volume::Aabb;
use parry3d_f64::partitioning::{Bvh, BvhBuildStrategy, BvhNode};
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
    /// Each cylinder grown by [`UPRIGHT_MARGIN_M`] (a default for the
    /// other solids, never read).
    uprights: Vec<Upright>,
    bvh: Bvh,
}

/// How much a cylinder is grown for [`Upright::may_hit`], metres: far above
/// the closed form's rounding near a grazing ray (about 1e-12 m here) and
/// GJK's convergence (about 1e-13 m).
const UPRIGHT_MARGIN_M: f64 = 1e-6;

/// An upright (z-axis) solid cylinder, for a closed-form test that a ray
/// surely misses it: parry's GJK cast, which gives the rendered distance
/// and normal, then runs only where the ray may hit.
#[derive(Debug, Clone, Copy, Default)]
struct Upright {
    centre: Point3<f64>,
    radius_m: f64,
    half_height_m: f64,
}

impl Upright {
    /// False only when the ray from `o` along the unit `d` misses this
    /// (grown) cylinder, or enters it beyond `max_m` + the margin: then
    /// the cylinder itself is missed within `max_m` and GJK would say so.
    fn may_hit(&self, o: &Point3<f64>, d: &Vector3<f64>, max_m: f64) -> bool {
        let reach = max_m + UPRIGHT_MARGIN_M;
        let (x, y, z) = (
            o.x - self.centre.x,
            o.y - self.centre.y,
            o.z - self.centre.z,
        );
        let (r, hh) = (self.radius_m, self.half_height_m);
        // The side: where the ray's horizontal track is within the radius.
        let a = d.x * d.x + d.y * d.y;
        let (mut t0, mut t1) = if a < 1e-9 {
            // Nearly vertical: the track moves at most sqrt(a) per metre.
            if (x * x + y * y).sqrt() > r + a.sqrt() * reach {
                return false;
            }
            (f64::NEG_INFINITY, f64::INFINITY)
        } else {
            let b = x * d.x + y * d.y;
            let disc = b * b - a * (x * x + y * y - r * r);
            if disc < 0.0 {
                return false;
            }
            let s = disc.sqrt();
            ((-b - s) / a, (-b + s) / a)
        };
        // The caps: where it is within the height.
        if d.z.abs() < 1e-12 {
            if z.abs() > hh {
                return false;
            }
        } else {
            let (za, zb) = ((-hh - z) / d.z, (hh - z) / d.z);
            t0 = t0.max(za.min(zb));
            t1 = t1.min(za.max(zb));
        }
        t0 <= t1 && t1 >= 0.0 && t0 <= reach
    }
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
        let uprights = city
            .objects
            .iter()
            .map(|o| match o.solid {
                Solid::Cylinder {
                    radius,
                    half_height,
                } => Upright {
                    centre: o.centre,
                    radius_m: radius + UPRIGHT_MARGIN_M,
                    half_height_m: half_height + UPRIGHT_MARGIN_M,
                },
                _ => Upright::default(),
            })
            .collect();
        Self {
            prims,
            aabbs,
            uprights,
            bvh,
        }
    }

    /// The nearest hit along the unit direction `dir` from `origin` within
    /// `max_m` metres, objects and ground plane together.
    pub fn cast_ray(&self, origin: &Point3<f64>, dir: &Vector3<f64>, max_m: f64) -> Option<Hit> {
        let ray = Ray::new(*origin, *dir);
        let ground = (dir.z < -1e-9)
            .then(|| -origin.z / dir.z)
            .filter(|&t| t >= 0.0 && t <= max_m);
        let limit = ground.unwrap_or(max_m);
        // A cylinder's GJK cast gives its normal with its distance: kept
        // for the nearest one, so the hit's normal needs no second cast
        // (the same call's, bit for bit).
        let cylinder_hit: Cell<Option<(u32, f64, Vector3<f64>)>> = Cell::new(None);
        let best = if self.prims.is_empty() {
            None
        } else {
            let slabs = InvRay::new(&ray);
            // parry's `Bvh::cast_ray` is this `find_best` with each node's
            // `Aabb::cast_local_ray`; `InvRay::node_cost` is that test with the
            // ray's reciprocals computed once instead of three divisions a
            // node: the same values, so the same traversal and hit.
            self.bvh.find_best(
                limit,
                |node, best| slabs.node_cost(node, best),
                |leaf, best| {
                    let (p, iso) = &self.prims[leaf as usize];
                    match p {
                        Prim::Cuboid(s) => s.cast_ray(iso, &ray, best, true),
                        Prim::Cylinder(s) => {
                            if !self.uprights[leaf as usize].may_hit(origin, dir, best) {
                                return None;
                            }
                            let hit = s.cast_ray_and_get_normal(iso, &ray, best, true)?;
                            let t = hit.time_of_impact;
                            if cylinder_hit.get().is_none_or(|(_, kept, _)| t < kept) {
                                cylinder_hit.set(Some((leaf, t, hit.normal)));
                            }
                            Some(t)
                        }
                        Prim::Ball(s) => s.cast_ray(iso, &ray, best, true),
                    }
                },
            )
        };
        match best {
            Some((leaf, t)) if ground.is_none_or(|g| t < g) => {
                let (p, iso) = &self.prims[leaf as usize];
                let normal = match cylinder_hit.get() {
                    Some((l, kept, n)) if l == leaf && kept == t => n,
                    _ => p
                        .shape()
                        .cast_ray_and_get_normal(iso, &ray, t + 1e-6, true)
                        .map_or(-*dir, |i| i.normal),
                };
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

/// A ray with the reciprocals of its direction, for the slab test of the
/// BVH's nodes.
struct InvRay {
    origin: [f64; 3],
    dir: [f64; 3],
    inv: [f64; 3],
}

impl InvRay {
    fn new(ray: &Ray) -> Self {
        let (o, d) = (ray.origin, ray.dir);
        Self {
            origin: [o.x, o.y, o.z],
            dir: [d.x, d.y, d.z],
            inv: [1.0 / d.x, 1.0 / d.y, 1.0 / d.z],
        }
    }

    /// parry 0.25.3's `BvhNode::cast_ray(ray, max_m)` (its solid
    /// `Aabb::cast_local_ray`, `Real::MAX` for a miss), operation for
    /// operation, with `1 / dir[i]` read from [`Self::inv`] (IEEE division is
    /// exact to the last bit, so the value is the one parry computes).
    #[inline]
    fn node_cost(&self, node: &BvhNode, max_m: f64) -> f64 {
        let (mins, maxs) = (node.mins(), node.maxs());
        let mut tmin: f64 = 0.0;
        let mut tmax: f64 = max_m;
        for i in 0..3 {
            if self.dir[i] == 0.0 {
                if self.origin[i] < mins[i] || self.origin[i] > maxs[i] {
                    return f64::MAX;
                }
            } else {
                let denom = self.inv[i];
                let mut near = (mins[i] - self.origin[i]) * denom;
                let mut far = (maxs[i] - self.origin[i]) * denom;
                if near > far {
                    std::mem::swap(&mut near, &mut far);
                }
                tmin = tmin.max(near);
                tmax = tmax.min(far);
                if tmin > tmax {
                    return f64::MAX;
                }
            }
        }
        tmin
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

    fn upright(centre: Point3<f64>, radius: f64, half: f64) -> (Cylinder, Isometry3<f64>, Upright) {
        let turn = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2);
        (
            Cylinder::new(half, radius),
            Isometry3::from_parts(centre.coords.into(), turn),
            Upright {
                centre,
                radius_m: radius + UPRIGHT_MARGIN_M,
                half_height_m: half + UPRIGHT_MARGIN_M,
            },
        )
    }

    #[test]
    fn the_cylinder_pretest_rules_out_clear_misses_only() {
        let (_, _, u) = upright(Point3::new(10.0, 0.0, 5.0), 2.0, 5.0);
        let o = Point3::origin();
        // Straight at it, past it, above it, behind the origin, beyond reach.
        assert!(u.may_hit(&o, &Vector3::x(), 100.0));
        assert!(!u.may_hit(&o, &Vector3::y(), 100.0));
        assert!(!u.may_hit(&Point3::new(0.0, 0.0, 10.5), &Vector3::x(), 100.0));
        assert!(!u.may_hit(&Point3::new(20.0, 0.0, 5.0), &Vector3::x(), 100.0));
        assert!(!u.may_hit(&o, &Vector3::x(), 7.9));
        assert!(u.may_hit(&o, &Vector3::x(), 8.0));
        // Inside it: the solid cast's distance is 0.
        assert!(u.may_hit(&Point3::new(10.0, 0.0, 5.0), &Vector3::y(), 1.0));
        // Straight down onto its cap, and down beside it.
        assert!(u.may_hit(&Point3::new(11.0, 0.5, 30.0), &-Vector3::z(), 100.0));
        assert!(!u.may_hit(&Point3::new(12.5, 0.0, 30.0), &-Vector3::z(), 100.0));
    }

    proptest::proptest! {
        /// Wherever parry's GJK cast finds a cylinder within reach, the
        /// closed-form pretest lets it through (so skipping the cast where
        /// the pretest says no changes no rendered pixel).
        #[test]
        fn the_cylinder_pretest_never_drops_a_gjk_hit(
            c in (-20.0..20.0f64, -20.0..20.0f64, 0.0..30.0f64),
            r in 0.2..6.0f64,
            half in 0.5..20.0f64,
            o in (-40.0..40.0f64, -40.0..40.0f64, 0.0..60.0f64),
            d in (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64),
            aim in 0.0..1.0f64,
            max in 1.0..200.0f64,
        ) {
            let centre = Point3::new(c.0, c.1, c.2);
            let (shape, iso, u) = upright(centre, r, half);
            let origin = Point3::new(o.0, o.1, o.2);
            // Half the rays are aimed near the cylinder, so hits and grazes are common.
            let random = Vector3::new(d.0, d.1, d.2);
            let towards = centre - origin + Vector3::new(d.0 * r, d.1 * r, d.2 * half) * 1.2;
            let dir = if aim < 0.5 { towards } else { random };
            proptest::prop_assume!(dir.norm() > 1e-6);
            let dir = dir.normalize();
            let hit = shape.cast_ray(&iso, &Ray::new(origin, dir), max, true);
            if hit.is_some() {
                proptest::prop_assert!(u.may_hit(&origin, &dir, max), "{hit:?}");
            }
        }
    }

    proptest::proptest! {
        /// The node test with the ray's reciprocals gives parry's own node
        /// test bit for bit (hits, misses, rays along an axis, a node the
        /// ray starts in), so the traversal and every rendered pixel are
        /// parry's `Bvh::cast_ray`'s.
        #[test]
        fn the_node_test_with_reciprocals_is_parrys_bit_for_bit(
            lo in (-50.0..50.0f64, -50.0..50.0f64, 0.0..40.0f64),
            size in (0.0..30.0f64, 0.0..30.0f64, 0.0..60.0f64),
            o in (-80.0..80.0f64, -80.0..80.0f64, 0.0..90.0f64),
            d in (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64),
            axis in 0usize..4,
            max in 0.0..400.0f64,
        ) {
            let mins = Point3::new(lo.0, lo.1, lo.2);
            let node = BvhNode::leaf(Aabb::new(mins, mins + Vector3::new(size.0, size.1, size.2)), 0);
            // Axis 3: a general direction; 0-2: one or two components zero.
            let mut dir = Vector3::new(d.0, d.1, d.2);
            if axis < 3 {
                dir[axis] = 0.0;
                dir[(axis + 1) % 3] *= f64::from(u8::from(d.0 > 0.0));
            }
            proptest::prop_assume!(dir.norm() > 1e-9);
            let ray = Ray::new(Point3::new(o.0, o.1, o.2), dir.normalize());
            for limit in [max, f64::MAX] {
                let want = node.cast_ray(&ray, limit);
                let got = InvRay::new(&ray).node_cost(&node, limit);
                proptest::prop_assert_eq!(got.to_bits(), want.to_bits());
            }
        }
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
