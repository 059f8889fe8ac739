//! The UAV's five cameras (front, rear, left, right, down; appendix A.2),
//! 90 degree field of view (the down camera's its own, [`CameraConfig::down_fov_deg`]),
//! rendered by ray casting against the scene BVH.
//!
//! Body frame: `x` forward, `y` left, `z` up; the body yaws with the flight
//! direction and never rolls or pitches. The down camera's image top points
//! forward.

use nalgebra::{Point3, Vector3};

use crate::city::City;
use crate::error::{Result, SimError};
use crate::image::ViewImage;
use crate::kinematics::Pose;
use crate::scene::Scene;
use crate::semantic::SemanticClass;

/// One of the five views.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum View {
    /// Looking forward.
    Front,
    /// Looking backward.
    Rear,
    /// Looking left.
    Left,
    /// Looking right.
    Right,
    /// Looking down.
    Down,
}

impl View {
    /// The five views in the paper's order.
    pub const ALL: [View; 5] = [View::Front, View::Rear, View::Left, View::Right, View::Down];

    /// `front`, `rear`, `left`, `right`, `down`.
    pub fn as_str(self) -> &'static str {
        match self {
            View::Front => "front",
            View::Rear => "rear",
            View::Left => "left",
            View::Right => "right",
            View::Down => "down",
        }
    }

    /// `(forward, up)` unit vectors in the world for body yaw `yaw_rad`.
    fn basis(self, yaw_rad: f64) -> (Vector3<f64>, Vector3<f64>) {
        let (s, c) = yaw_rad.sin_cos();
        let fwd = Vector3::new(c, s, 0.0);
        let left = Vector3::new(-s, c, 0.0);
        match self {
            View::Front => (fwd, Vector3::z()),
            View::Rear => (-fwd, Vector3::z()),
            View::Left => (left, Vector3::z()),
            View::Right => (-left, Vector3::z()),
            View::Down => (-Vector3::z(), fwd),
        }
    }
}

/// Camera parameters shared by the five views.
///
/// The default is 48x48: a pixel then spans 1.9 degrees, 1.3 m at 40 m, so a
/// 5.2 x 2.4 x 2 m car covers several pixels from 40 m (a test checks it); at
/// 32x32 a car that far falls between pixel rows as often as not.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraConfig {
    /// Image width, pixels.
    pub width: usize,
    /// Image height, pixels.
    pub height: usize,
    /// Horizontal field of view of the four side views, degrees.
    pub fov_deg: f64,
    /// Field of view of the down view, degrees (square pixels, as the
    /// others; 90, TravelUAV's, by default). Narrower, its pixels are finer
    /// on the ground it looks at: at 60 degrees and the 30 m cruise a pixel
    /// spans 0.72 m (1.25 m at 90) and the footprint is 35 m wide (60 m at
    /// 90). Measured as a default and not adopted (docs/history/43): a
    /// network trained on one field refuses to fly another.
    pub down_fov_deg: f64,
    /// Depth clip, metres (TravelUAV: 100).
    pub max_depth_m: f64,
    /// Colour range, metres: surfaces fade into haze up to here, so the far
    /// ground meets the sky at the horizon.
    pub visibility_m: f64,
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            width: 48,
            height: 48,
            fov_deg: 90.0,
            down_fov_deg: 90.0,
            max_depth_m: 100.0,
            visibility_m: 300.0,
        }
    }
}

impl CameraConfig {
    /// Checks the parameters.
    pub fn validate(&self) -> Result<()> {
        let bad = |field, value: String, reason| {
            Err(SimError::InvalidConfig {
                field,
                value,
                reason,
            })
        };
        if !(1..=1024).contains(&self.width) {
            return bad("width", self.width.to_string(), "must be in 1..=1024");
        }
        if !(1..=1024).contains(&self.height) {
            return bad("height", self.height.to_string(), "must be in 1..=1024");
        }
        if !(self.fov_deg > 1.0 && self.fov_deg < 170.0) {
            return bad("fov_deg", self.fov_deg.to_string(), "must be in (1, 170)");
        }
        if !(self.down_fov_deg > 1.0 && self.down_fov_deg < 170.0) {
            return bad(
                "down_fov_deg",
                self.down_fov_deg.to_string(),
                "must be in (1, 170)",
            );
        }
        if !(self.max_depth_m.is_finite() && self.max_depth_m > 1.0) {
            return bad(
                "max_depth_m",
                self.max_depth_m.to_string(),
                "must be finite and > 1",
            );
        }
        Ok(())
    }
}

/// Renders views of one city.
#[derive(Debug, Clone)]
pub struct Renderer {
    config: CameraConfig,
    /// Per pixel `(x, y)` image-plane offsets of the side views,
    /// precomputed.
    plane: Vec<(f64, f64)>,
    /// The same for the down view ([`CameraConfig::down_fov_deg`]).
    down_plane: Vec<(f64, f64)>,
}

const LIGHT: Vector3<f64> = Vector3::new(0.35, 0.25, 0.9);

/// Each pixel's `(x, y)` offset on the image plane at unit distance
/// (right, up), row-major, for a field of view of `fov_deg` degrees.
fn plane_offsets(config: &CameraConfig, fov_deg: f64) -> Vec<(f64, f64)> {
    let tan = (fov_deg.to_radians() / 2.0).tan();
    let aspect = config.height as f64 / config.width as f64;
    let mut plane = Vec::with_capacity(config.width * config.height);
    for i in 0..config.height {
        for j in 0..config.width {
            let x = (2.0 * (j as f64 + 0.5) / config.width as f64 - 1.0) * tan;
            let y = (1.0 - 2.0 * (i as f64 + 0.5) / config.height as f64) * tan * aspect;
            plane.push((x, y));
        }
    }
    plane
}

impl CameraConfig {
    /// The field of view of `view`, degrees.
    pub fn view_fov_deg(&self, view: View) -> f64 {
        if view == View::Down {
            self.down_fov_deg
        } else {
            self.fov_deg
        }
    }

    /// The unit ray of every pixel of `view` in the body frame (`x`
    /// forward, `y` left, `z` up), row-major: the directions the renderer
    /// casts, along which each pixel's depth is measured (metres along the
    /// ray), so `ray * depth` is the surface point a pixel sees.
    pub fn body_rays(&self, view: View) -> Vec<Vector3<f64>> {
        let (fwd, up) = view.basis(0.0);
        let right = fwd.cross(&up);
        plane_offsets(self, self.view_fov_deg(view))
            .into_iter()
            .map(|(x, y)| (fwd + right * x + up * y).normalize())
            .collect()
    }
}

impl Renderer {
    /// A renderer with validated camera parameters.
    pub fn new(config: CameraConfig) -> Result<Self> {
        config.validate()?;
        Ok(Self {
            plane: plane_offsets(&config, config.fov_deg),
            down_plane: plane_offsets(&config, config.down_fov_deg),
            config,
        })
    }

    /// Its camera parameters.
    pub fn config(&self) -> &CameraConfig {
        &self.config
    }

    /// Renders one view from `pose`.
    pub fn render(&self, city: &City, scene: &Scene, pose: &Pose, view: View) -> ViewImage {
        let (fwd, up) = view.basis(pose.yaw_rad);
        let right = fwd.cross(&up);
        let light = LIGHT.normalize();
        let max = self.config.max_depth_m;
        let vis = self.config.visibility_m;
        let mut img = ViewImage::new(self.config.width, self.config.height);
        let sky = SemanticClass::Sky.base_colour().map(f64::from);
        let plane = if view == View::Down {
            &self.down_plane
        } else {
            &self.plane
        };
        for (k, &(x, y)) in plane.iter().enumerate() {
            let dir = (fwd + right * x + up * y).normalize();
            let (rgb, depth, class) = match scene.cast_ray(&pose.position, &dir, vis) {
                Some(hit) => {
                    let p: Point3<f64> = pose.position + dir * hit.distance_m;
                    let (class, base) = match hit.object {
                        Some(i) => (city.objects[i].class, city.objects[i].rgb),
                        None => {
                            let c = city.ground_class(p.x, p.y);
                            (c, c.base_colour())
                        }
                    };
                    let lambert = 0.55 + 0.45 * hit.normal.dot(&light).max(0.0);
                    let haze = (hit.distance_m / vis).powf(1.5) * 0.85;
                    let rgb = [0, 1, 2].map(|c| {
                        let lit = f64::from(base[c]) * lambert;
                        (lit * (1.0 - haze) + sky[c] * haze).clamp(0.0, 255.0) as u8
                    });
                    (rgb, hit.distance_m.min(max), class)
                }
                None => {
                    // A vertical gradient keeps the horizon visible.
                    let g = 1.0 - 0.25 * dir.z.max(0.0);
                    (sky.map(|c| (c * g) as u8), max, SemanticClass::Sky)
                }
            };
            img.rgb[3 * k..3 * k + 3].copy_from_slice(&rgb);
            img.depth_m[k] = depth as f32;
            img.semantic[k] = class as u8;
        }
        img
    }

    /// Renders the five views, in [`View::ALL`] order.
    pub fn render_all(&self, city: &City, scene: &Scene, pose: &Pose) -> [ViewImage; 5] {
        View::ALL.map(|v| self.render(city, scene, pose, v))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn body_rays_are_the_pixels_directions_in_the_body_frame() {
        let cfg = CameraConfig {
            width: 4,
            height: 2,
            ..CameraConfig::default()
        };
        let front = cfg.body_rays(View::Front);
        assert_eq!(front.len(), 8);
        assert!(front.iter().all(|r| (r.norm() - 1.0).abs() < 1e-12));
        // Row 0, column 0: forward, to the left (negative right = +y) and
        // up; at 90 degrees the plane offsets are x = -0.75, y = 0.25.
        let want = Vector3::new(1.0, 0.75, 0.25).normalize();
        assert!((front[0] - want).norm() < 1e-12, "{:?}", front[0]);
        // The down view looks at -z with its image top forward.
        let down = cfg.body_rays(View::Down);
        assert!(down.iter().all(|r| r.z < -0.5));
        assert!(down[0].x > 0.0 && down[7].x < 0.0);
        // The left view looks at +y.
        assert!(cfg.body_rays(View::Left).iter().all(|r| r.y > 0.5));
    }

    #[test]
    fn the_down_view_has_its_own_field_of_view() {
        let wide = CameraConfig {
            width: 4,
            height: 2,
            ..CameraConfig::default()
        };
        assert_eq!(wide.view_fov_deg(View::Down), 90.0);
        let narrow = CameraConfig {
            down_fov_deg: 60.0,
            ..wide
        };
        assert_eq!(narrow.view_fov_deg(View::Down), 60.0);
        assert_eq!(narrow.view_fov_deg(View::Front), 90.0);
        // The side views do not move.
        for view in [View::Front, View::Rear, View::Left, View::Right] {
            assert_eq!(narrow.body_rays(view), wide.body_rays(view), "{view:?}");
        }
        // Row 0, column 0 of the down view: image top forward (+x), image
        // right -y; the plane offsets (-0.75, 0.25) scaled by tan 30 deg.
        let t = 30f64.to_radians().tan();
        let want = Vector3::new(0.25 * t, 0.75 * t, -1.0).normalize();
        let got = narrow.body_rays(View::Down)[0];
        assert!((got - want).norm() < 1e-12, "{got:?}");
        let want90 = Vector3::new(0.25, 0.75, -1.0).normalize();
        assert!((wide.body_rays(View::Down)[0] - want90).norm() < 1e-12);
        // Out of range: named.
        for bad in [0.5, 170.0, f64::NAN] {
            let cfg = CameraConfig {
                down_fov_deg: bad,
                ..CameraConfig::default()
            };
            let err = cfg.validate().expect_err("refused").to_string();
            assert!(err.contains("down_fov_deg"), "{err}");
            assert!(Renderer::new(cfg).is_err());
        }
    }
}
