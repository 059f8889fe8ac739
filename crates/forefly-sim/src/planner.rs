//! The expert: a collision-free, near-shortest route from any position to
//! the goal above the target.
//!
//! The route climbs vertically to a cruise altitude, follows a shortest path
//! on a 2 m occupancy grid of every building and tower and of everything else
//! that reaches above the cruise altitude (inflated by a clearance), shortcut
//! by line of sight (so it may cut across a park, a square or the river),
//! then glides straight down onto the goal above the target from about where
//! the target comes into the down camera's view. The grid's distance field is computed once per
//! goal (Dijkstra from the goal), so a query from any pose costs only a walk
//! down the field, which is what labelling a learner's states needs.

use std::cmp::Ordering;
use std::collections::{BinaryHeap, VecDeque};

use nalgebra::{Point2, Point3, Vector3};

use crate::city::{City, Solid};
use crate::error::{Result, SimError};
use crate::kinematics::{Action, Pose};
use crate::semantic::SemanticClass;

/// Planner parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlannerConfig {
    /// Grid cell side, metres.
    pub cell_m: f64,
    /// Cruise altitude, metres.
    pub cruise_altitude_m: f64,
    /// Horizontal clearance kept from obstacles, metres.
    pub clearance_m: f64,
    /// Vertical clearance above obstacles that are overflown, metres.
    pub overfly_margin_m: f64,
    /// Spacing of the resampled route, metres (at most).
    pub step_m: f64,
    /// Altitude of the final hover above the target's base, metres (raised
    /// to [`PlannerConfig::clearance_m`] above whatever stands in the goal
    /// column). 14 m keeps the target inside the 20 m success sphere and a
    /// learner's stop, which varies by a metre or two, clear of the tallest
    /// object a target can be (a statue, 10.4 m): at 8 m, a model that
    /// learned to stop over cars and tents descended into unseen statues.
    pub final_altitude_m: f64,
    /// Horizontal distance from the goal, metres, at which the route leaves
    /// the cruise altitude for a straight glide to the goal, as TravelUAV's
    /// trajectories approach and descend onto their target: about where a
    /// 90-degree down camera at cruise first sees a target on the ground,
    /// so the approach starts when the landing notice can fire (with a
    /// narrower down view, less: 17 m at 60 degrees, docs/history/43). 0: fly to
    /// above the goal and descend vertically. Where something stands under
    /// the glide, the route falls back to the vertical descent.
    pub glide_start_m: f64,
    /// A state off the cruise altitude by at most this much (metres; a
    /// policy's drift) rejoins it while flying on, reaching it
    /// [`PlannerConfig::rejoin_m`] further along the route, instead of
    /// correcting with a pure vertical move first. It stays above anything
    /// that is overflown at cruise (below `cruise - overfly_margin_m`).
    pub rejoin_band_m: f64,
    /// Horizontal metres over which a drifted altitude is corrected.
    pub rejoin_m: f64,
    /// Routes keep to the middle of the free space, as a pilot keeps to the
    /// middle of a street: the grid search charges extra for cells within
    /// this distance (metres) of a blocked cell, and a line-of-sight
    /// shortcut may not pass closer to one than this (or than its ends
    /// are). 0: shortest paths that hug the clearance.
    pub centre_m: f64,
    /// Extra cost, per unit step, of a cell next to a blocked one (falling
    /// linearly to 0 at [`PlannerConfig::centre_m`]).
    pub centre_weight: f64,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        Self {
            cell_m: 2.0,
            cruise_altitude_m: 30.0,
            clearance_m: 4.0,
            overfly_margin_m: 5.0,
            step_m: 5.0,
            final_altitude_m: 14.0,
            glide_start_m: 28.0,
            rejoin_band_m: 3.0,
            rejoin_m: 20.0,
            centre_m: 4.0,
            centre_weight: 3.0,
        }
    }
}

/// Which cells of the cruise plane are blocked.
#[derive(Debug, Clone)]
pub struct Occupancy {
    origin: Point2<f64>,
    cell_m: f64,
    nx: usize,
    ny: usize,
    blocked: Vec<bool>,
    /// Highest top (metres) of anything within the clearance of each cell.
    top: Vec<f32>,
    /// Distance (metres) from each cell to the nearest blocked one.
    clear: Vec<f32>,
    /// [`PlannerConfig::centre_m`].
    centre_m: f64,
}

impl Occupancy {
    /// Rasterises every object reaching above `cruise - margin`, inflated by
    /// the clearance, over the city and a street's width around it.
    pub fn new(city: &City, cfg: &PlannerConfig) -> Self {
        let pad = city.config.street_m;
        let origin = Point2::new(-pad, -pad);
        let extent = city.config.size_m + 2.0 * pad;
        let nx = (extent / cfg.cell_m).ceil() as usize;
        let ny = nx;
        let mut blocked = vec![false; nx * ny];
        let mut top = vec![0.0f32; nx * ny];
        for o in &city.objects {
            // Buildings and towers are never overflown (routes keep to streets
            // and parks, as urban UAV rules ask); anything else only when it
            // stays below the cruise altitude with a margin.
            let structure = matches!(o.class, SemanticClass::Building | SemanticClass::Tower);
            let blocks = structure || o.top_m() > cfg.cruise_altitude_m - cfg.overfly_margin_m;
            let (hx, hy, round) = match o.solid {
                Solid::Box { half } => (half.x, half.y, false),
                Solid::Cylinder { radius, .. } | Solid::Ball { radius } => (radius, radius, true),
            };
            let c = cfg.clearance_m;
            let i0 = (((o.centre.x - hx - c) - origin.x) / cfg.cell_m)
                .floor()
                .max(0.0) as usize;
            let i1 = ((((o.centre.x + hx + c) - origin.x) / cfg.cell_m).ceil() as usize).min(nx);
            let j0 = (((o.centre.y - hy - c) - origin.y) / cfg.cell_m)
                .floor()
                .max(0.0) as usize;
            let j1 = ((((o.centre.y + hy + c) - origin.y) / cfg.cell_m).ceil() as usize).min(ny);
            for j in j0..j1 {
                for i in i0..i1 {
                    let x = origin.x + (i as f64 + 0.5) * cfg.cell_m;
                    let y = origin.y + (j as f64 + 0.5) * cfg.cell_m;
                    let (dx, dy) = ((x - o.centre.x).abs(), (y - o.centre.y).abs());
                    // Distance from the cell centre to the footprint, plus half a
                    // cell so no corner of the cell is closer than the clearance.
                    let d = if round {
                        (dx.hypot(dy) - hx).max(0.0)
                    } else {
                        (dx - hx).max(0.0).hypot((dy - hy).max(0.0))
                    };
                    if d < c + cfg.cell_m * 0.71 {
                        blocked[j * nx + i] |= blocks;
                        top[j * nx + i] = top[j * nx + i].max(o.top_m() as f32);
                    }
                }
            }
        }
        Self {
            origin,
            cell_m: cfg.cell_m,
            nx,
            ny,
            clear: clearance_field(&blocked, nx, ny, cfg.cell_m),
            blocked,
            top,
            centre_m: cfg.centre_m,
        }
    }

    fn clear_at(&self, p: Point2<f64>) -> f64 {
        self.cell_of(p.x, p.y)
            .map_or(0.0, |(i, j)| f64::from(self.clear[j * self.nx + i]))
    }

    /// Whether the straight segment `a -> b` (metres) keeps `margin_m` above
    /// everything standing within the clearance of its cells.
    fn overflies(&self, a: &Point3<f64>, b: &Point3<f64>, margin_m: f64) -> bool {
        let n = ((b - a).norm() / (self.cell_m * 0.25)).ceil().max(1.0) as usize;
        (0..=n).all(|k| {
            let p = a + (b - a) * (k as f64 / n as f64);
            self.cell_of(p.x, p.y)
                .is_some_and(|(i, j)| p.z >= f64::from(self.top[j * self.nx + i]) + margin_m)
        })
    }

    fn cell_of(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        let i = ((x - self.origin.x) / self.cell_m).floor();
        let j = ((y - self.origin.y) / self.cell_m).floor();
        (i >= 0.0 && j >= 0.0 && (i as usize) < self.nx && (j as usize) < self.ny)
            .then_some((i as usize, j as usize))
    }

    fn centre(&self, i: usize, j: usize) -> Point2<f64> {
        Point2::new(
            self.origin.x + (i as f64 + 0.5) * self.cell_m,
            self.origin.y + (j as f64 + 0.5) * self.cell_m,
        )
    }

    /// Whether the cruise-plane point `(x, y)` is blocked (outside = blocked).
    pub fn is_blocked(&self, x: f64, y: f64) -> bool {
        self.cell_of(x, y)
            .is_none_or(|(i, j)| self.blocked[j * self.nx + i])
    }

    /// Whether the straight segment stays on free cells, at least
    /// [`PlannerConfig::centre_m`] from blocked ones (or as far as its
    /// ends are, where they are closer).
    fn line_of_sight(&self, a: Point2<f64>, b: Point2<f64>) -> bool {
        let keep = self.centre_m.min(self.clear_at(a)).min(self.clear_at(b)) - 1e-6;
        let n = ((b - a).norm() / (self.cell_m * 0.25)).ceil().max(1.0) as usize;
        (0..=n).all(|k| {
            let p = a + (b - a) * (k as f64 / n as f64);
            !self.is_blocked(p.x, p.y) && self.clear_at(p) >= keep
        })
    }

    /// The nearest free cell to `(i, j)` (breadth-first).
    fn nearest_free(&self, i: usize, j: usize) -> Option<(usize, usize)> {
        let mut seen = vec![false; self.blocked.len()];
        let mut queue = VecDeque::from([(i, j)]);
        seen[j * self.nx + i] = true;
        while let Some((i, j)) = queue.pop_front() {
            if !self.blocked[j * self.nx + i] {
                return Some((i, j));
            }
            for (di, dj) in [(1i64, 0i64), (-1, 0), (0, 1), (0, -1)] {
                let (ni, nj) = (i as i64 + di, j as i64 + dj);
                if ni >= 0 && nj >= 0 && (ni as usize) < self.nx && (nj as usize) < self.ny {
                    let k = nj as usize * self.nx + ni as usize;
                    if !seen[k] {
                        seen[k] = true;
                        queue.push_back((ni as usize, nj as usize));
                    }
                }
            }
        }
        None
    }
}

#[derive(PartialEq)]
struct Entry(f32, usize);

impl Eq for Entry {}

impl PartialOrd for Entry {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Entry {
    fn cmp(&self, other: &Self) -> Ordering {
        other.0.total_cmp(&self.0).then(other.1.cmp(&self.1))
    }
}

const NEIGHBOURS: [(i64, i64, f32); 8] = [
    (1, 0, 1.0),
    (-1, 0, 1.0),
    (0, 1, 1.0),
    (0, -1, 1.0),
    (1, 1, std::f32::consts::SQRT_2),
    (1, -1, std::f32::consts::SQRT_2),
    (-1, 1, std::f32::consts::SQRT_2),
    (-1, -1, std::f32::consts::SQRT_2),
];

/// Distance (metres) from every cell to the nearest blocked cell or the
/// grid's edge: a two-pass chamfer transform (steps of 1 and sqrt 2 cells).
fn clearance_field(blocked: &[bool], nx: usize, ny: usize, cell_m: f64) -> Vec<f32> {
    let (a, d) = (cell_m as f32, cell_m as f32 * std::f32::consts::SQRT_2);
    let mut f: Vec<f32> = (0..nx * ny)
        .map(|k| {
            let (i, j) = (k % nx, k / nx);
            if blocked[k] {
                0.0
            } else if i == 0 || j == 0 || i + 1 == nx || j + 1 == ny {
                a
            } else {
                f32::INFINITY
            }
        })
        .collect();
    let pass = |f: &mut Vec<f32>, i: usize, j: usize, steps: &[(i64, i64, f32)]| {
        let k = j * nx + i;
        for &(di, dj, w) in steps {
            let (ni, nj) = (i as i64 + di, j as i64 + dj);
            if ni >= 0 && nj >= 0 && (ni as usize) < nx && (nj as usize) < ny {
                let v = f[nj as usize * nx + ni as usize] + w;
                if v < f[k] {
                    f[k] = v;
                }
            }
        }
    };
    let forward = [(-1, 0, a), (0, -1, a), (-1, -1, d), (1, -1, d)];
    let backward = [(1, 0, a), (0, 1, a), (1, 1, d), (-1, 1, d)];
    for j in 0..ny {
        for i in 0..nx {
            pass(&mut f, i, j, &forward);
        }
    }
    for j in (0..ny).rev() {
        for i in (0..nx).rev() {
            pass(&mut f, i, j, &backward);
        }
    }
    f
}

/// Corners closer than this (metres) are skipped by [`Expert::action`], well
/// above the world's stop threshold.
const MIN_LEG_M: f64 = 1.0;

/// Metres kept above anything under a glide towards the goal.
const GLIDE_MARGIN_M: f64 = 2.0;

/// The expert for one goal: queryable from any position.
#[derive(Debug, Clone)]
pub struct Expert {
    cfg: PlannerConfig,
    occ: Occupancy,
    /// Grid distance to the goal cell (cells), `INFINITY` when unreachable.
    dist: Vec<f32>,
    goal: Point3<f64>,
    map_seed: u64,
}

impl Expert {
    /// Plans towards the hover point `hover` (metres): the route ends at the
    /// free grid cell nearest to it horizontally, at its altitude.
    pub fn new(
        city: &City,
        occ: &Occupancy,
        hover: &Point3<f64>,
        cfg: &PlannerConfig,
    ) -> Result<Self> {
        let target = hover;
        let no_route = || SimError::NoRoute {
            map_seed: city.seed,
            from_x: f64::NAN,
            from_y: f64::NAN,
            to_x: target.x,
            to_y: target.y,
        };
        let (gi, gj) = occ.cell_of(target.x, target.y).ok_or_else(no_route)?;
        let (gi, gj) = occ.nearest_free(gi, gj).ok_or_else(no_route)?;
        let mut dist = vec![f32::INFINITY; occ.blocked.len()];
        let mut heap = BinaryHeap::new();
        let g = gj * occ.nx + gi;
        dist[g] = 0.0;
        heap.push(Entry(0.0, g));
        while let Some(Entry(d, k)) = heap.pop() {
            if d > dist[k] {
                continue;
            }
            let (i, j) = ((k % occ.nx) as i64, (k / occ.nx) as i64);
            for (di, dj, w) in NEIGHBOURS {
                let (ni, nj) = (i + di, j + dj);
                if ni < 0 || nj < 0 || ni as usize >= occ.nx || nj as usize >= occ.ny {
                    continue;
                }
                let nk = nj as usize * occ.nx + ni as usize;
                // Diagonal moves may not cut a blocked corner.
                let corner = di != 0
                    && dj != 0
                    && (occ.blocked[j as usize * occ.nx + ni as usize]
                        || occ.blocked[nj as usize * occ.nx + i as usize]);
                if occ.blocked[nk] || corner {
                    continue;
                }
                let near = if cfg.centre_m > 0.0 {
                    (1.0 - f64::from(occ.clear[nk]) / cfg.centre_m).max(0.0)
                } else {
                    0.0
                };
                let nd = d + w * (1.0 + (cfg.centre_weight * near) as f32);
                if nd < dist[nk] {
                    dist[nk] = nd;
                    heap.push(Entry(nd, nk));
                }
            }
        }
        let c = occ.centre(gi, gj);
        // Hover above whatever stands in the goal column (a statue, a tree).
        let top = column_top(city, c, cfg.clearance_m);
        let goal = Point3::new(c.x, c.y, hover.z.max(top + cfg.clearance_m));
        Ok(Self {
            cfg: *cfg,
            occ: occ.clone(),
            dist,
            goal,
            map_seed: city.seed,
        })
    }

    /// The hover point the route ends at.
    pub fn goal(&self) -> Point3<f64> {
        self.goal
    }

    /// The corner points of the route from `from`: `from`, the climb (or,
    /// for a small drift, the point where the cruise altitude is rejoined),
    /// the cruise corners, the start of the glide (or the point above the
    /// goal) and the goal. Within [`PlannerConfig::glide_start_m`] of the
    /// goal with a clear line, straight to the goal.
    pub fn corners(&self, from: &Point3<f64>) -> Result<Vec<Point3<f64>>> {
        let no_route = || SimError::NoRoute {
            map_seed: self.map_seed,
            from_x: from.x,
            from_y: from.y,
            to_x: self.goal.x,
            to_y: self.goal.y,
        };
        let cruise = self.cfg.cruise_altitude_m;
        let mut out = vec![*from];
        let horizontal = (from.xy() - self.goal.xy()).norm();
        // On the approach: straight to the goal when nothing is in the way.
        let approaching = horizontal <= self.cfg.glide_start_m + 1e-6
            && from.z <= cruise + 0.5
            && self.occ.overflies(from, &self.goal, GLIDE_MARGIN_M);
        if horizontal < self.cfg.cell_m || approaching {
            out.push(self.goal);
            return Ok(out);
        }
        let (si, sj) = self.occ.cell_of(from.x, from.y).ok_or_else(no_route)?;
        let (fi, fj) = self.occ.nearest_free(si, sj).ok_or_else(no_route)?;
        if !self.dist[fj * self.occ.nx + fi].is_finite() {
            return Err(no_route());
        }
        // Cells down the distance field.
        let mut cells = vec![(fi, fj)];
        let (mut i, mut j) = (fi, fj);
        while self.dist[j * self.occ.nx + i] > 0.0 {
            let here = self.dist[j * self.occ.nx + i];
            let mut best = (here, i, j);
            for (di, dj, _) in NEIGHBOURS {
                let (ni, nj) = (i as i64 + di, j as i64 + dj);
                if ni < 0 || nj < 0 || ni as usize >= self.occ.nx || nj as usize >= self.occ.ny {
                    continue;
                }
                let d = self.dist[nj as usize * self.occ.nx + ni as usize];
                if d < best.0 {
                    best = (d, ni as usize, nj as usize);
                }
            }
            if best.1 == i && best.2 == j {
                return Err(no_route());
            }
            (i, j) = (best.1, best.2);
            cells.push((i, j));
        }
        let mut pts: Vec<Point2<f64>> = cells.iter().map(|&(i, j)| self.occ.centre(i, j)).collect();
        if si == fi && sj == fj {
            pts[0] = from.xy();
        }
        pts.push(self.goal.xy());
        // Line-of-sight shortcuts.
        let mut corners = vec![pts[0]];
        let mut k = 0;
        while k + 1 < pts.len() {
            let mut far = k + 1;
            while far + 1 < pts.len() && self.occ.line_of_sight(pts[k], pts[far + 1]) {
                far += 1;
            }
            corners.push(pts[far]);
            k = far;
        }
        // The approach: leave the last leg `glide_start_m` before the goal.
        let glide = (self.cfg.glide_start_m > 0.0).then(|| {
            let n = corners.len();
            let prev = corners[n.saturating_sub(2)];
            let leg = self.goal.xy() - prev;
            let from_prev = leg.norm() <= self.cfg.glide_start_m || n < 2;
            let g = if from_prev {
                prev
            } else {
                self.goal.xy() - leg.normalize() * self.cfg.glide_start_m
            };
            (g, from_prev)
        });
        let glide = glide.filter(|(g, _)| {
            self.occ
                .overflies(&Point3::new(g.x, g.y, cruise), &self.goal, GLIDE_MARGIN_M)
        });
        let start_xy = corners[0];
        let drift = from.z - cruise;
        let rejoin = (start_xy - from.xy()).norm() <= 1e-9
            && drift.abs() <= self.cfg.rejoin_band_m
            && corners.len() > 1;
        if (start_xy - from.xy()).norm() > 1e-9 {
            // Leave a blocked cell at the current altitude first.
            out.push(Point3::new(start_xy.x, start_xy.y, from.z));
        }
        // The 2-D cruise corners after the start, the glide's start last.
        let mut cruise_xy: Vec<Point2<f64>> = corners[1..].to_vec();
        if let Some((g, from_prev)) = glide {
            cruise_xy.pop();
            if !from_prev {
                cruise_xy.push(g);
            }
        }
        if rejoin && drift.abs() > 0.5 {
            // Correct a drifted altitude while flying on along the first leg.
            if let Some(&next) = cruise_xy.first() {
                let leg = next - start_xy;
                let p = start_xy + leg * (self.cfg.rejoin_m / leg.norm().max(1e-9)).min(1.0);
                out.push(Point3::new(p.x, p.y, cruise));
            }
        } else if drift.abs() > 0.5 {
            out.push(Point3::new(start_xy.x, start_xy.y, cruise));
        }
        for c in &cruise_xy {
            out.push(Point3::new(c.x, c.y, cruise));
        }
        out.push(self.goal);
        out.dedup_by(|a, b| (*a - *b).norm() < 1e-9);
        Ok(out)
    }

    /// The route from `from`, resampled so consecutive points are at most
    /// `step_m` apart; corners are kept exactly, so turns stay sharp.
    pub fn route(&self, from: &Point3<f64>) -> Result<Vec<Point3<f64>>> {
        Ok(resample(&self.corners(from)?, self.cfg.step_m))
    }

    /// The expert's action from `pose`: towards the next route point, or stop
    /// when the goal is reached.
    pub fn action(&self, pose: &Pose) -> Result<Action> {
        if (pose.position - self.goal).norm() < 1.0 {
            return Ok(Action::STOP);
        }
        let mut corners = self.corners(&pose.position)?;
        // A corner a hair ahead (the glide's start, say) would read as a stop.
        while corners.len() > 2 && (corners[1] - pose.position).norm() < MIN_LEG_M {
            corners.remove(1);
        }
        let next = resample(&corners[..2.min(corners.len())], self.cfg.step_m)
            .get(1)
            .copied()
            .unwrap_or(self.goal);
        Ok(Action::toward(pose.world_to_body(&(next - pose.position))))
    }
}

/// The highest top (metres) of any object whose footprint comes within
/// `radius_m` of `xy`; 0 when the column is clear.
fn column_top(city: &City, xy: Point2<f64>, radius_m: f64) -> f64 {
    city.objects
        .iter()
        .filter(|o| {
            let (dx, dy) = ((xy.x - o.centre.x).abs(), (xy.y - o.centre.y).abs());
            let d = match o.solid {
                Solid::Box { half } => (dx - half.x).max(0.0).hypot((dy - half.y).max(0.0)),
                Solid::Cylinder { radius, .. } | Solid::Ball { radius } => {
                    (dx.hypot(dy) - radius).max(0.0)
                }
            };
            d < radius_m
        })
        .map(|o| o.top_m())
        .fold(0.0, f64::max)
}

/// Splits every segment into equal parts no longer than `step_m`.
pub fn resample(corners: &[Point3<f64>], step_m: f64) -> Vec<Point3<f64>> {
    let mut out: Vec<Point3<f64>> = corners.first().copied().into_iter().collect();
    for w in corners.windows(2) {
        let d: Vector3<f64> = w[1] - w[0];
        let n = (d.norm() / step_m).ceil().max(1.0) as usize;
        for k in 1..=n {
            out.push(w[0] + d * (k as f64 / n as f64));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::city::CityConfig;
    use crate::scene::Scene;

    #[test]
    fn routes_are_collision_free_and_reach_the_goal() {
        let city = City::generate(5, &CityConfig::default()).expect("valid");
        let scene = Scene::new(&city);
        let cfg = PlannerConfig::default();
        let occ = Occupancy::new(&city, &cfg);
        let mut checked = 0;
        for target in city.landmarks.iter().filter(|l| l.height_m < 10.0).take(6) {
            let hover = target.position + Vector3::new(0.0, 0.0, cfg.final_altitude_m);
            let expert = Expert::new(&city, &occ, &hover, &cfg).expect("plannable");
            let start = Point3::new(city.x_streets[1].centre, city.y_streets[1].centre, 5.0);
            let route = expert.route(&start).expect("route");
            assert_eq!(route[0], start);
            assert!((route.last().copied().expect("non-empty") - expert.goal()).norm() < 1e-9);
            assert!((expert.goal() - target.position).norm() < 20.0);
            for w in route.windows(2) {
                assert!((w[1] - w[0]).norm() <= cfg.step_m + 1e-9);
                assert!(
                    !scene.sweep_hits(&w[0], &w[1], 1.0),
                    "collision on {:?} -> {:?}",
                    w[0],
                    w[1]
                );
            }
            checked += 1;
        }
        assert!(checked > 0);
    }

    #[test]
    fn routes_glide_onto_the_goal_and_rejoin_the_cruise_while_flying_on() {
        let city = City::generate(5, &CityConfig::default()).expect("valid");
        let cfg = PlannerConfig::default();
        let occ = Occupancy::new(&city, &cfg);
        let cruise = cfg.cruise_altitude_m;
        let (mut glides, mut drifts) = (0, 0);
        for target in city.landmarks.iter().filter(|l| l.height_m < 10.0).take(6) {
            let hover = target.position + Vector3::new(0.0, 0.0, cfg.final_altitude_m);
            let expert = Expert::new(&city, &occ, &hover, &cfg).expect("plannable");
            let start = Point3::new(city.x_streets[1].centre, city.y_streets[1].centre, 5.0);
            if (start.xy() - expert.goal().xy()).norm() < cfg.glide_start_m + 20.0 {
                continue;
            }
            let corners = expert.corners(&start).expect("route");
            let n = corners.len();
            let (g, goal) = (corners[n - 2], corners[n - 1]);
            assert_eq!(goal, expert.goal());
            if (g.xy() - goal.xy()).norm() > 1.0 {
                // The approach: from cruise, at most glide_start_m out, straight on.
                assert_eq!(g.z, cruise);
                assert!((g.xy() - goal.xy()).norm() <= cfg.glide_start_m + 1e-9);
                glides += 1;
                let mid = g + (goal - g) * 0.5;
                let a = expert
                    .action(&Pose {
                        position: mid,
                        yaw_rad: 0.0,
                    })
                    .expect("action");
                assert!((a.direction - (goal - mid).normalize()).norm() < 1e-9);
            }
            // A state drifted 2 m below cruise far from the goal keeps flying on
            // while it climbs back; 10 m below, it climbs first.
            let route = expert.route(&start).expect("route");
            let Some(p) = route
                .iter()
                .find(|p| p.z == cruise && (p.xy() - goal.xy()).norm() > 60.0)
            else {
                continue;
            };
            let action = |dz: f64| {
                let pose = Pose {
                    position: Point3::new(p.x, p.y, cruise - dz),
                    yaw_rad: 0.0,
                };
                expert.action(&pose).expect("action").direction
            };
            let d = action(2.0);
            assert!(d.z > 0.0 && d.xy().norm() > 2.0 * d.z, "{d:?}");
            let d = action(10.0);
            assert!(d.xy().norm() < 1e-9 && d.z > 0.0, "{d:?}");
            drifts += 1;
        }
        assert!(glides > 0 && drifts > 0, "{glides} glides, {drifts} drifts");
    }

    #[test]
    fn the_clearance_field_measures_metres_to_the_nearest_blocked_cell() {
        // 7 x 5 cells of 2 m, one blocked at (3, 2).
        let (nx, ny) = (7, 5);
        let mut blocked = vec![false; nx * ny];
        blocked[2 * nx + 3] = true;
        let f = clearance_field(&blocked, nx, ny, 2.0);
        assert_eq!(f[2 * nx + 3], 0.0);
        assert_eq!(f[2 * nx + 4], 2.0);
        assert_eq!(f[nx + 4], 2.0 * std::f32::consts::SQRT_2);
        // The grid's edge counts as one cell away.
        assert_eq!(f[0], 2.0);
        assert_eq!(f[2 * nx], 2.0);
    }

    #[test]
    fn routes_keep_to_the_middle_of_the_street() {
        let city = City::generate(5, &CityConfig::default()).expect("valid");
        let centred = PlannerConfig::default();
        let hugging = PlannerConfig {
            centre_m: 0.0,
            ..centred
        };
        let (mut c_sum, mut h_sum, mut n) = (0.0, 0.0, 0);
        for target in city.landmarks.iter().filter(|l| l.height_m < 10.0).take(6) {
            let start = Point3::new(city.x_streets[1].centre, city.y_streets[1].centre, 5.0);
            for (cfg, sum) in [(&centred, &mut c_sum), (&hugging, &mut h_sum)] {
                let occ = Occupancy::new(&city, cfg);
                let hover = target.position + Vector3::new(0.0, 0.0, cfg.final_altitude_m);
                let expert = Expert::new(&city, &occ, &hover, cfg).expect("plannable");
                let cruise: Vec<_> = expert
                    .route(&start)
                    .expect("route")
                    .into_iter()
                    .filter(|p| p.z == cfg.cruise_altitude_m)
                    .collect();
                // Clearance up to centre_m (open squares would swamp the mean).
                *sum += cruise
                    .iter()
                    .map(|p| occ.clear_at(p.xy()).min(centred.centre_m))
                    .sum::<f64>()
                    / cruise.len().max(1) as f64;
            }
            n += 1;
        }
        assert!(n > 0);
        // Farther from obstacles on average than the shortest paths.
        assert!(
            c_sum > h_sum + 0.1 * n as f64,
            "{c_sum} vs {h_sum} over {n}"
        );
    }

    #[test]
    fn resample_keeps_corners() {
        let c = [
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(12.0, 0.0, 0.0),
            Point3::new(12.0, 3.0, 0.0),
        ];
        let r = resample(&c, 5.0);
        assert_eq!(r.len(), 1 + 3 + 1);
        assert_eq!(r[3], c[1]);
        assert_eq!(r[4], c[2]);
    }
}
