//! The navigation aids of TravelUAV's closed loop, as one vector per state
//! for the model's guidance token ([`forefly_model::ForeFlyConfig::guidance_dims`]).
//!
//! TravelUAV, where the paper's numbers are measured, gives its model more
//! than the instruction and the views (its `prepare_data_to_inputs` and
//! `Assist`): the history is expressed in a frame at the start whose `x` axis
//! points horizontally at the target, the prompt carries the current position
//! in that frame, and an assistant adds a "landing" notice once a detector
//! finds the target in the front or down camera. Here:
//!
//! | index | value |
//! |---|---|
//! | 0, 1 | `cos δ`, `sin δ`: the start-to-target bearing in the current body frame (radians, counter-clockwise) |
//! | 2, 3 | the position relative to the start in the target frame (`x` towards the target, `y` left), metres / [`GUIDANCE_SCALE_M`] |
//! | 4 | the height above the start, metres / [`GUIDANCE_Z_SCALE_M`] (finer: climb, cruise and landing differ by metres) |
//! | 5 | at [`LandingNotice::Ideal`] only: 1 when the target is inside the down camera's field of view (an ideal detector: the world has no occluder above a target), else 0 |
//!
//! The distance to the target is not given (TravelUAV gives none). At
//! [`LandingNotice::None`], the default of a run, the vector stops at index
//! 4: where to descend and stop is then the model's to find, from its views,
//! its memories and the instruction's words. A network trained with the
//! clearance entries reads eight more after these ([`crate::ClearanceSensor`],
//! [`crate::clearance_in_frame`]: measured from its own depth views, not
//! from the world), its width saying which ([`crate::BatchShape::for_guidance_dims`]).

/// Metres per unit of the height entry.
pub const GUIDANCE_Z_SCALE_M: f64 = 10.0;

/// Width of the guidance vector with the ideal landing notice (the widest).
pub const GUIDANCE_DIMS: usize = 6;

/// Whether the guidance token carries a landing notice: TravelUAV's two
/// assistant levels, without its detector (issue 17).
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum LandingNotice {
    /// No notice: the vector's first five entries only (the default).
    #[default]
    None,
    /// TravelUAV's ground-truth assistant level: index 5 is 1 exactly when
    /// the target's true centre is inside the down camera's footprint.
    Ideal,
}

impl LandingNotice {
    /// Both levels.
    pub const ALL: [LandingNotice; 2] = [LandingNotice::None, LandingNotice::Ideal];

    /// The width of the guidance vector at this level.
    pub fn dims(self) -> usize {
        match self {
            LandingNotice::None => GUIDANCE_DIMS - 1,
            LandingNotice::Ideal => GUIDANCE_DIMS,
        }
    }

    /// The level of a network whose guidance token reads `dims` values.
    pub fn for_dims(dims: usize) -> Option<Self> {
        Self::ALL.into_iter().find(|l| l.dims() == dims)
    }

    /// `none` or `ideal`, as on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            LandingNotice::None => "none",
            LandingNotice::Ideal => "ideal",
        }
    }
}

impl std::fmt::Display for LandingNotice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for LandingNotice {
    type Err = crate::AgentError;
    fn from_str(name: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|l| l.as_str() == name)
            .ok_or_else(|| crate::AgentError::UnknownLandingNotice {
                name: name.to_owned(),
            })
    }
}

/// Metres per unit of the position entries.
pub const GUIDANCE_SCALE_M: f64 = 100.0;

/// What the guidance needs of the world's cameras.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GuidanceConfig {
    /// Full angle of the downward cone inside which the ideal landing
    /// notice fires, degrees: 90, the footprint of TravelUAV's 90-degree
    /// down camera, whatever field the down view is rendered with
    /// ([`forefly_sim::CameraConfig::down_fov_deg`]; the notice is not a
    /// view).
    pub notice_fov_deg: f64,
    /// Whether the vector ends with the landing notice.
    pub landing: LandingNotice,
}

impl Default for GuidanceConfig {
    /// A 90-degree cone, with the ideal notice (what the `bearing`
    /// baselines stop on).
    fn default() -> Self {
        Self {
            notice_fov_deg: 90.0,
            landing: LandingNotice::Ideal,
        }
    }
}

impl GuidanceConfig {
    /// The width of its vectors ([`LandingNotice::dims`]).
    pub fn dims(&self) -> usize {
        self.landing.dims()
    }
}

/// The start-to-target bearing (radians, counter-clockwise from `x`): the
/// yaw of TravelUAV's target-aligned start frame, in which the model reads
/// its history and predicts its waypoints. A start directly above the target
/// has bearing 0 (the world's `x`).
pub fn start_bearing(start: [f64; 3], target: [f64; 3]) -> f64 {
    let (dx, dy) = (target[0] - start[0], target[1] - start[1]);
    if dx.hypot(dy) > 1e-9 {
        dy.atan2(dx)
    } else {
        0.0
    }
}

/// Rotates `v` by `angle_rad` (radians) about the vertical axis
/// (counter-clockwise seen from above); lengths keep their unit (metres).
pub fn rotate_yaw(v: [f64; 3], angle_rad: f64) -> [f64; 3] {
    let (s, c) = angle_rad.sin_cos();
    [c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]]
}

/// The guidance vector of the state at `position` with `yaw_rad` (metres,
/// radians), for an episode that started at `start` towards `target`
/// (the target object's centre), [`start_bearing`] giving the frame; all
/// six entries, of which a network reads the first [`GuidanceConfig::dims`]
/// (index 5, the notice, is computed whatever the level, for the baselines
/// that stop on it).
pub fn guidance(
    start: [f64; 3],
    target: [f64; 3],
    position: [f64; 3],
    yaw_rad: f64,
    cfg: &GuidanceConfig,
) -> [f32; GUIDANCE_DIMS] {
    let bearing = start_bearing(start, target);
    let delta = bearing - yaw_rad;
    let (s, c) = bearing.sin_cos();
    let (px, py, pz) = (
        position[0] - start[0],
        position[1] - start[1],
        position[2] - start[2],
    );
    let along = c * px + s * py;
    let left = -s * px + c * py;
    let above = position[2] - target[2];
    let off = (position[0] - target[0]).hypot(position[1] - target[1]);
    let half = (cfg.notice_fov_deg.to_radians() / 2.0).tan();
    let seen = above > 0.0 && off <= above * half;
    [
        delta.cos() as f32,
        delta.sin() as f32,
        (along / GUIDANCE_SCALE_M) as f32,
        (left / GUIDANCE_SCALE_M) as f32,
        (pz / GUIDANCE_Z_SCALE_M) as f32,
        if seen { 1.0 } else { 0.0 },
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bearing_position_and_notice_are_exact() {
        let cfg = GuidanceConfig::default();
        // Start at the origin facing +x; target 100 m along +y (90 deg left).
        let g = guidance([0.0; 3], [0.0, 100.0, 0.0], [0.0, 0.0, 0.0], 0.0, &cfg);
        assert!(g[0].abs() < 1e-7 && (g[1] - 1.0).abs() < 1e-7);
        assert_eq!(&g[2..], &[0.0, 0.0, 0.0, 0.0]);
        // Having turned to face +y, the target is straight ahead.
        let g = guidance(
            [0.0; 3],
            [0.0, 100.0, 0.0],
            [0.0, 0.0, 0.0],
            std::f64::consts::FRAC_PI_2,
            &cfg,
        );
        assert!((g[0] - 1.0).abs() < 1e-7 && g[1].abs() < 1e-7);
        // 40 m towards the target, 10 m to the right of the line, 30 m up:
        // 70 m short of it horizontally, outside the 30 m down footprint.
        let g = guidance([0.0; 3], [0.0, 100.0, 0.0], [10.0, 40.0, 30.0], 0.0, &cfg);
        assert!((g[2] - 0.4).abs() < 1e-7 && (g[3] + 0.1).abs() < 1e-7);
        assert!((g[4] - 3.0).abs() < 1e-7 && g[5] == 0.0);
        // 20 m away at 30 m above it: inside (tan 45 deg * 30 m = 30 m).
        let g = guidance([0.0; 3], [0.0, 100.0, 0.0], [0.0, 80.0, 30.0], 0.0, &cfg);
        assert_eq!(g[5], 1.0);
        // Below the target's centre: never seen from above.
        let g = guidance([0.0; 3], [0.0, 100.0, 5.0], [0.0, 100.0, 4.0], 0.0, &cfg);
        assert_eq!(g[5], 0.0);
    }
}
