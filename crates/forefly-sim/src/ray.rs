//! Analytic ray casts against the city's solids (axis-aligned boxes,
//! upright cylinders, balls): the entry distance and the outward normal in
//! one pass. parry casts a ray into a cylinder by GJK (iterations of
//! support points and simplex projections) and the renderer then asked it
//! again for the normal; here each solid is the intersection of slabs and a
//! disc or a ball, solved in closed form.

use nalgebra::{Point3, Vector3};

use crate::city::Solid;

/// Where the ray `origin + t dir` enters `solid` (centred at `centre`),
/// if it does at `t <= max_m`: `(t, outward unit normal)`, metres along the
/// ray. A ray starting inside (or on the surface) enters at `t = 0`, its
/// normal then `-dir` (solid objects, as parry's `solid` casts). `dir` need
/// not be unit; `t` is in its units.
pub(crate) fn cast_solid(
    solid: &Solid,
    centre: &Point3<f64>,
    origin: &Point3<f64>,
    dir: &Vector3<f64>,
    max_m: f64,
) -> Option<(f64, Vector3<f64>)> {
    let rel = origin - centre;
    let mut span = Span::all();
    match *solid {
        Solid::Box { half } => {
            for axis in 0..3 {
                span.slab(rel[axis], dir[axis], half[axis], axis)?;
            }
        }
        Solid::Cylinder {
            radius,
            half_height,
        } => {
            span.slab(rel.z, dir.z, half_height, 2)?;
            let (t0, t1) = circle(rel.x, rel.y, dir.x, dir.y, radius)?;
            span.meet(t0, t1, Face::Side);
        }
        Solid::Ball { radius } => {
            let (t0, t1) = ball(&rel, dir, radius)?;
            span.meet(t0, t1, Face::Side);
        }
    }
    let (t, face) = span.entry(max_m)?;
    if t == 0.0 {
        return Some((0.0, -dir.normalize()));
    }
    let normal = match face {
        Face::Axis(axis, sign) => {
            let mut n = Vector3::zeros();
            n[axis] = sign;
            n
        }
        Face::Side => {
            let p = rel + dir * t;
            match *solid {
                Solid::Ball { .. } => p.normalize(),
                _ => Vector3::new(p.x, p.y, 0.0).normalize(),
            }
        }
    };
    Some((t, normal))
}

/// The face a ray enters through.
#[derive(Debug, Clone, Copy)]
enum Face {
    /// A slab's face: axis and the normal's sign along it.
    Axis(usize, f64),
    /// A cylinder's side or a ball's surface.
    Side,
}

/// The interval of `t` inside every constraint so far, and the face of its
/// lower end.
#[derive(Debug, Clone, Copy)]
struct Span {
    enter: f64,
    exit: f64,
    face: Face,
}

impl Span {
    fn all() -> Self {
        Self {
            enter: f64::NEG_INFINITY,
            exit: f64::INFINITY,
            face: Face::Side,
        }
    }

    /// Narrows to the entry interval `[t0, t1]` of a constraint.
    fn meet(&mut self, t0: f64, t1: f64, face: Face) {
        if t0 > self.enter {
            self.enter = t0;
            self.face = face;
        }
        self.exit = self.exit.min(t1);
    }

    /// Narrows to the slab `|rel + t d| <= half` along `axis`; `None` when a
    /// ray parallel to it starts outside.
    fn slab(&mut self, rel: f64, d: f64, half: f64, axis: usize) -> Option<()> {
        if d == 0.0 {
            return (rel.abs() <= half).then_some(());
        }
        let (near, sign) = if d > 0.0 { (-half, -1.0) } else { (half, 1.0) };
        let t0 = (near - rel) / d;
        let t1 = (-near - rel) / d;
        self.meet(t0, t1, Face::Axis(axis, sign));
        Some(())
    }

    /// The entry distance (0 from inside) when the interval is not empty,
    /// not behind the origin and starts by `max_m`.
    fn entry(self, max_m: f64) -> Option<(f64, Face)> {
        if self.enter > self.exit || self.exit < 0.0 {
            return None;
        }
        let t = self.enter.max(0.0);
        (t <= max_m).then_some((t, self.face))
    }
}

/// The roots of `a t^2 + 2 b t + c = 0` (`a > 0`), smaller first, computed
/// without cancellation; `None` when there are none.
fn roots(a: f64, b: f64, c: f64) -> Option<(f64, f64)> {
    let disc = b * b - a * c;
    if disc < 0.0 {
        return None;
    }
    let q = -(b + disc.sqrt().copysign(b));
    if q == 0.0 {
        // b = 0 and c = 0: a double root at the origin.
        return Some((0.0, 0.0));
    }
    let (r0, r1) = (q / a, c / q);
    Some((r0.min(r1), r0.max(r1)))
}

/// The interval of `t` where `(x + t dx, y + t dy)` is inside the disc of
/// `radius` about the origin.
fn circle(x: f64, y: f64, dx: f64, dy: f64, radius: f64) -> Option<(f64, f64)> {
    let a = dx * dx + dy * dy;
    let c = x * x + y * y - radius * radius;
    if a == 0.0 {
        // Parallel to the axis: inside for every t, or never.
        return (c <= 0.0).then_some((f64::NEG_INFINITY, f64::INFINITY));
    }
    roots(a, x * dx + y * dy, c)
}

/// The interval of `t` where `rel + t d` is inside the ball of `radius`
/// about the origin.
fn ball(rel: &Vector3<f64>, d: &Vector3<f64>, radius: f64) -> Option<(f64, f64)> {
    let a = d.norm_squared();
    if a == 0.0 {
        return None;
    }
    roots(a, rel.dot(d), rel.norm_squared() - radius * radius)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Isometry3, UnitQuaternion};
    use parry3d_f64::query::{Ray, RayCast};
    use parry3d_f64::shape::{Ball, Cuboid, Cylinder};
    use proptest::prelude::*;

    fn parry(
        solid: &Solid,
        centre: &Point3<f64>,
        origin: &Point3<f64>,
        dir: &Vector3<f64>,
        max_m: f64,
    ) -> Option<(f64, Vector3<f64>)> {
        let ray = Ray::new(*origin, *dir);
        let t = centre.coords;
        let hit = match *solid {
            Solid::Box { half } => Cuboid::new(half).cast_ray_and_get_normal(
                &Isometry3::translation(t.x, t.y, t.z),
                &ray,
                max_m,
                true,
            ),
            Solid::Cylinder {
                radius,
                half_height,
            } => {
                let upright = UnitQuaternion::from_axis_angle(
                    &Vector3::x_axis(),
                    std::f64::consts::FRAC_PI_2,
                );
                Cylinder::new(half_height, radius).cast_ray_and_get_normal(
                    &Isometry3::from_parts(t.into(), upright),
                    &ray,
                    max_m,
                    true,
                )
            }
            Solid::Ball { radius } => Ball::new(radius).cast_ray_and_get_normal(
                &Isometry3::translation(t.x, t.y, t.z),
                &ray,
                max_m,
                true,
            ),
        };
        hit.map(|h| (h.time_of_impact, h.normal))
    }

    #[test]
    fn known_hits() {
        let c = Point3::new(10.0, 0.0, 5.0);
        let o = Point3::origin();
        let x = Vector3::x();
        let cube = Solid::Box {
            half: Vector3::new(2.0, 3.0, 6.0),
        };
        let (t, n) = cast_solid(&cube, &c, &o, &x, 100.0).expect("hit");
        assert_eq!(t, 8.0);
        assert_eq!(n, -Vector3::x());
        assert!(cast_solid(&cube, &c, &o, &x, 7.9).is_none(), "beyond max");
        assert!(cast_solid(&cube, &c, &o, &-x, 100.0).is_none(), "behind");
        let column = Solid::Cylinder {
            radius: 1.0,
            half_height: 5.0,
        };
        let (t, n) = cast_solid(&column, &c, &o, &x, 100.0).expect("hit");
        assert_eq!(t, 9.0);
        assert_eq!(n, -Vector3::x());
        // Straight down onto the top cap.
        let above = Point3::new(10.0, 0.5, 30.0);
        let (t, n) = cast_solid(&column, &c, &above, &-Vector3::z(), 100.0).expect("cap");
        assert_eq!(t, 20.0);
        assert_eq!(n, Vector3::z());
        let ball = Solid::Ball { radius: 2.0 };
        let (t, n) = cast_solid(&ball, &c, &Point3::new(0.0, 0.0, 5.0), &x, 100.0).expect("hit");
        assert_eq!(t, 8.0);
        assert_eq!(n, -Vector3::x());
        // From inside: at once, facing back along the ray.
        let (t, n) = cast_solid(&cube, &c, &c, &x, 100.0).expect("inside");
        assert_eq!((t, n), (0.0, -Vector3::x()));
    }

    fn solid() -> impl Strategy<Value = Solid> {
        prop_oneof![
            (0.5..20.0f64, 0.5..20.0f64, 0.5..60.0f64).prop_map(|(x, y, z)| Solid::Box {
                half: Vector3::new(x, y, z)
            }),
            (0.2..8.0f64, 0.5..20.0f64).prop_map(|(radius, half_height)| Solid::Cylinder {
                radius,
                half_height
            }),
            (0.3..6.0f64).prop_map(|radius| Solid::Ball { radius }),
        ]
    }

    fn grown(s: &Solid, by: f64) -> Solid {
        match *s {
            Solid::Box { half } => Solid::Box {
                half: half.add_scalar(by),
            },
            Solid::Cylinder {
                radius,
                half_height,
            } => Solid::Cylinder {
                radius: radius + by,
                half_height: half_height + by,
            },
            Solid::Ball { radius } => Solid::Ball {
                radius: radius + by,
            },
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(4000))]
        /// The closed forms agree with parry's casts (GJK for cylinders) on
        /// whether, where and through which face a ray enters.
        #[test]
        fn agrees_with_parry(
            s in solid(),
            centre in (-30.0..30.0f64, -30.0..30.0f64, 0.0..40.0f64),
            origin in (-80.0..80.0f64, -80.0..80.0f64, 0.0..90.0f64),
            toward in (-30.0..30.0f64, -30.0..30.0f64, 0.0..40.0f64),
            jitter in (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64),
        ) {
            let c = Point3::new(centre.0, centre.1, centre.2);
            let o = Point3::new(origin.0, origin.1, origin.2);
            // Aim near the solid so that most rays hit.
            let aim = Point3::new(toward.0, toward.1, toward.2) - o
                + Vector3::new(jitter.0, jitter.1, jitter.2) * 20.0;
            prop_assume!(aim.norm() > 1e-3);
            let d = aim.normalize();
            let ours = cast_solid(&s, &c, &o, &d, 300.0);
            let theirs = parry(&s, &c, &o, &d, 300.0);
            match (ours, theirs) {
                (None, None) => {}
                (Some((t, n)), Some((u, m))) => {
                    prop_assert!((t - u).abs() < 1e-6 * (1.0 + u), "{t} vs {u}");
                    // GJK's normals on a cylinder's side are good to about
                    // 1e-4; the closed form's are exact.
                    if t > 0.0 {
                        prop_assert!((n - m).norm() < 1e-3, "{n:?} vs {m:?}");
                    }
                }
                (a, b) => {
                    // A grazing ray falls either side within rounding: it
                    // misses the solid shrunk by a micrometre and hits it
                    // grown by one.
                    let shrunk = cast_solid(&grown(&s, -1e-6), &c, &o, &d, 300.0);
                    let wider = cast_solid(&grown(&s, 1e-6), &c, &o, &d, 300.0);
                    prop_assert!(
                        shrunk.is_none() && wider.is_some(),
                        "ours {a:?} parry {b:?}"
                    );
                }
            }
        }
    }
}
