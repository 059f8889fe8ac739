//! The clearance entries of the guidance token: how far the UAV could fly
//! in each direction before its sphere touches a surface its own depth
//! views see (issue 17: avoidance the network learns from its inputs, with
//! no hand-written rule between it and the UAV).
//!
//! A measurement, not a decision: the five depth views are a point cloud
//! around the UAV (as for [`crate::DepthReflex`]), and each value is the
//! free distance of a sweep of the UAV's sphere (its radius plus a metre)
//! along one direction, at most [`CLEARANCE_REACH_M`], divided by it. Per
//! state, [`CLEARANCE_HEADINGS`] level headings of the body frame
//! (heading `k` at `k * 360 / 16` degrees counter-clockwise from forward)
//! and straight down are kept with the features ([`CLEARANCE_VALUES`]);
//! the network reads the level ones turned into the frame its actions are
//! in ([`clearance_in_frame`]: eight headings 45 degrees apart,
//! [`CLEARANCE_DIMS`]). The down value is not read (a network given it,
//! with near states drawn four times, stopped far from the target nearly
//! three times as often as the default; without it the wrong stops still
//! grew, less: docs/history/46-clearance-from-the-depth-views.md); it
//! marks the near states training draws more often. Nothing of the
//! target or of the map is read: blank views, which see nothing, measure
//! every direction free.

use forefly_data::DEPTH_RANGE_M;
use forefly_sim::{CameraConfig, UavConfig, View};
use nalgebra::Vector3;

use crate::error::{AgentError, Result};
use crate::sweep::{BODY_MARGIN_M, sweep_free_m};

/// Level body-frame headings measured per state.
pub const CLEARANCE_HEADINGS: usize = 16;
/// Values kept per state: the headings, then down.
pub const CLEARANCE_VALUES: usize = CLEARANCE_HEADINGS + 1;
/// Entries the network reads: eight level headings of its action frame.
pub const CLEARANCE_DIMS: usize = 8;
/// The farthest a sweep looks, metres (three of the UAV's longest steps).
pub const CLEARANCE_REACH_M: f64 = 30.0;
/// Kept between the UAV's sphere and a surface, metres (the reflex's).
const CLEARANCE_MARGIN_M: f64 = 1.0;

/// Measures the clearance of one camera rig's depth views for one UAV.
#[derive(Debug, Clone)]
pub struct ClearanceSensor {
    /// Every pixel's body-frame ray, the five views in [`View::ALL`] order.
    rays: Vec<Vector3<f64>>,
    max_depth_m: f64,
    rho_m: f64,
    body_m: f64,
}

impl ClearanceSensor {
    /// The sensor of `camera`'s five views for `uav`.
    pub fn new(camera: &CameraConfig, uav: UavConfig) -> Self {
        Self {
            rays: View::ALL
                .iter()
                .flat_map(|&v| camera.body_rays(v))
                .collect(),
            max_depth_m: camera.max_depth_m,
            rho_m: uav.radius_m + CLEARANCE_MARGIN_M,
            body_m: uav.radius_m + BODY_MARGIN_M,
        }
    }

    /// The sensor of the built-in cameras rendered `width` x `height`
    /// pixels, for the built-in UAV (what every built-in frame is).
    pub fn for_frames(width: usize, height: usize) -> Self {
        let camera = CameraConfig {
            width,
            height,
            ..CameraConfig::default()
        };
        Self::new(&camera, UavConfig::default())
    }

    /// The [`CLEARANCE_VALUES`] of one observation from its depth bytes
    /// (`[5, H, W]`, [`forefly_data::depth_byte`]), each in `[0, 1]`.
    pub fn measure(&self, depth: &[u8]) -> Result<[f32; CLEARANCE_VALUES]> {
        if depth.len() != self.rays.len() {
            return Err(AgentError::ClearanceDepth {
                got: depth.len(),
                expected: self.rays.len(),
            });
        }
        // Only points the sphere can reach within the reach matter; the
        // clipped pixels (the sky) are none.
        let clip = self.max_depth_m - 1e-3;
        let near = CLEARANCE_REACH_M + self.rho_m;
        let points: Vec<Vector3<f64>> = self
            .rays
            .iter()
            .zip(depth)
            .filter_map(|(ray, &b)| {
                let d = f64::from(b) / 255.0 * f64::from(DEPTH_RANGE_M);
                (d < clip && d <= near).then(|| ray * d)
            })
            .collect();
        let mut out = [1.0f32; CLEARANCE_VALUES];
        if points.is_empty() {
            return Ok(out);
        }
        let free = |dir: Vector3<f64>| {
            let f = sweep_free_m(
                points.iter().copied(),
                &dir,
                CLEARANCE_REACH_M,
                self.rho_m,
                self.body_m,
            );
            (f / CLEARANCE_REACH_M) as f32
        };
        for (k, v) in out.iter_mut().take(CLEARANCE_HEADINGS).enumerate() {
            let a = heading_rad(k);
            *v = free(Vector3::new(a.cos(), a.sin(), 0.0));
        }
        out[CLEARANCE_HEADINGS] = free(-Vector3::z());
        Ok(out)
    }
}

/// Body heading `k`, radians counter-clockwise from forward.
fn heading_rad(k: usize) -> f64 {
    k as f64 * std::f64::consts::TAU / CLEARANCE_HEADINGS as f64
}

/// The [`CLEARANCE_DIMS`] entries the network reads of one state's
/// [`CLEARANCE_VALUES`]: heading `j` of the action frame (`j * 45` degrees
/// counter-clockwise from its `x`) is body heading `j * 45 + rotation_rad`
/// (radians; the frame-to-body yaw, [`crate::BatchShape::frame_to_body`]),
/// linearly interpolated between the two measured headings around it.
pub fn clearance_in_frame(values: &[f32], rotation_rad: f64) -> [f32; CLEARANCE_DIMS] {
    let mut out = [1.0f32; CLEARANCE_DIMS];
    if values.len() != CLEARANCE_VALUES {
        return out;
    }
    let step = std::f64::consts::TAU / CLEARANCE_HEADINGS as f64;
    let per = CLEARANCE_DIMS as f64;
    for (j, v) in out.iter_mut().enumerate() {
        let angle = (j as f64 * std::f64::consts::TAU / per + rotation_rad)
            .rem_euclid(std::f64::consts::TAU);
        let x = angle / step;
        let lo = (x.floor() as usize) % CLEARANCE_HEADINGS;
        let hi = (lo + 1) % CLEARANCE_HEADINGS;
        let w = (x - x.floor()) as f32;
        *v = values[lo] * (1.0 - w) + values[hi] * w;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 4 x 4 rig's depth bytes: open sky but a wall `metres` ahead
    /// filling the front view.
    fn wall_ahead(sensor: &ClearanceSensor, camera: &CameraConfig, metres: f64) -> Vec<u8> {
        let mut depth = vec![255u8; sensor.rays.len()];
        for (k, r) in camera.body_rays(View::Front).iter().enumerate() {
            depth[k] = forefly_data::depth_byte((metres / r.x) as f32);
        }
        depth
    }

    fn rig() -> (ClearanceSensor, CameraConfig) {
        let camera = CameraConfig {
            width: 4,
            height: 4,
            ..CameraConfig::default()
        };
        (ClearanceSensor::new(&camera, UavConfig::default()), camera)
    }

    #[test]
    fn open_sky_and_blank_views_are_free_everywhere() {
        let (sensor, _) = rig();
        assert_eq!(sensor.measure(&[255; 80]).expect("sky"), [1.0; 17]);
        // Blank views (depth 0): every point is the UAV's own centre,
        // which no move approaches.
        assert_eq!(sensor.measure(&[0; 80]).expect("blank"), [1.0; 17]);
        let e = sensor.measure(&[255; 79]).expect_err("short");
        assert!(e.to_string().contains("79"), "{e}");
    }

    #[test]
    fn a_wall_ahead_blocks_forward_and_leaves_the_back_free() {
        let (sensor, camera) = rig();
        // A wall 3 m ahead: its nearest points (3, ±0.75, ±0.75) m (each
        // pixel quantised to 100/255 m along its ray) touch the 2 m
        // sphere about 1.3 m along x.
        let depth = wall_ahead(&sensor, &camera, 3.0);
        let c = sensor.measure(&depth).expect("wall");
        let forward_m = f64::from(c[0]) * CLEARANCE_REACH_M;
        assert!((1.0..1.6).contains(&forward_m), "{forward_m}");
        // Behind and straight down nothing is seen.
        assert_eq!((c[8], c[16]), (1.0, 1.0));
        // 45 degrees off forward the sweep meets the wall later.
        assert!(c[2] > c[0] && c[2] < 1.0, "{c:?}");
    }

    #[test]
    fn the_frame_turns_the_headings_and_interpolates_between_them() {
        let mut v = [0.0f32; CLEARANCE_VALUES];
        for (k, x) in v.iter_mut().enumerate() {
            *x = k as f32 / 16.0;
        }
        // No rotation: frame heading j is body heading 2j.
        let same = clearance_in_frame(&v, 0.0);
        assert_eq!(same, [0.0, 0.125, 0.25, 0.375, 0.5, 0.625, 0.75, 0.875]);
        // A frame turned 90 degrees left of the body: frame x is body
        // heading 4 (90 degrees), and frame heading 7 (315) wraps to body 2.
        let turned = clearance_in_frame(&v, std::f64::consts::FRAC_PI_2);
        assert!((turned[0] - 0.25).abs() < 1e-6 && (turned[7] - 0.125).abs() < 1e-6);
        // Half way between two measured headings: their mean.
        let half = clearance_in_frame(&v, std::f64::consts::TAU / 32.0);
        assert!((half[0] - 0.5 / 16.0).abs() < 1e-6, "{half:?}");
    }
}
