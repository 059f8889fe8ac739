//! A bounding-volume tree for the cameras' rays: the objects' boxes split
//! by the surface-area heuristic over binned centres, leaves of a few
//! objects, walked nearest child first with a precomputed inverse
//! direction, pruned by the nearest hit so far. parry's `Bvh` answers the
//! same question through its generic ray-box cast (a clip with normals per
//! node), which was most of a frame's time once the solids were cast in
//! closed form ([`crate::ray`]).

use nalgebra::{Point3, Vector3};

use crate::city::Solid;
use crate::ray::cast_solid;

/// Objects per leaf, at most.
const LEAF: usize = 4;

/// Depth from which subtrees split at the median (halving them), so the
/// tree stays under [`STACK`] levels for any count of objects.
const MEDIAN_FROM: usize = 24;

/// The walk's stack: [`MEDIAN_FROM`] levels, then at most 32 of halving.
const STACK: usize = 64;

/// A box and where its contents are: a leaf's objects are
/// `order[first..first + count]`; an inner node's children are the nodes
/// `first` and `first + 1` (`count == 0`).
#[derive(Debug, Clone, Copy)]
struct Node {
    min: [f64; 3],
    max: [f64; 3],
    first: u32,
    count: u32,
}

/// The tree over a city's solids (metres, world frame).
#[derive(Debug, Clone, Default)]
pub(crate) struct RayTree {
    nodes: Vec<Node>,
    /// Object indices, leaf by leaf.
    order: Vec<u32>,
    solids: Vec<(Solid, Point3<f64>)>,
}

/// A solid's bounding box about its centre.
fn bounds(solid: &Solid, centre: &Point3<f64>) -> ([f64; 3], [f64; 3]) {
    let half = match *solid {
        Solid::Box { half } => half,
        Solid::Cylinder {
            radius,
            half_height,
        } => Vector3::new(radius, radius, half_height),
        Solid::Ball { radius } => Vector3::repeat(radius),
    };
    let lo = centre - half;
    let hi = centre + half;
    ([lo.x, lo.y, lo.z], [hi.x, hi.y, hi.z])
}

impl RayTree {
    /// The tree over `solids` (each with its centre); indices into it are
    /// what [`RayTree::cast`] returns.
    pub(crate) fn new(solids: Vec<(Solid, Point3<f64>)>) -> Self {
        let boxes: Vec<([f64; 3], [f64; 3])> = solids.iter().map(|(s, c)| bounds(s, c)).collect();
        let mut order: Vec<u32> = (0..solids.len() as u32).collect();
        let mut nodes = Vec::with_capacity(2 * solids.len() / LEAF + 1);
        if !solids.is_empty() {
            nodes.push(Node {
                min: [0.0; 3],
                max: [0.0; 3],
                first: 0,
                count: 0,
            });
            build(&mut nodes, 0, &mut order, 0, &boxes, 0);
        }
        Self {
            nodes,
            order,
            solids,
        }
    }

    /// The nearest object the ray `origin + t dir` enters at `t <= max_m`:
    /// its index, `t` and the outward normal there. Of objects entered at
    /// the same `t`, the lowest index.
    pub(crate) fn cast(
        &self,
        origin: &Point3<f64>,
        dir: &Vector3<f64>,
        max_m: f64,
    ) -> Option<(usize, f64, Vector3<f64>)> {
        if self.nodes.is_empty() {
            return None;
        }
        let o = [origin.x, origin.y, origin.z];
        let inv = [1.0 / dir.x, 1.0 / dir.y, 1.0 / dir.z];
        let mut best: Option<(usize, f64, Vector3<f64>)> = None;
        let mut limit = max_m;
        // Nodes to visit and where the ray enters them; the tree is at most
        // `STACK - 1` deep ([`build`]), and a walk holds at most one node
        // per level and one more.
        let mut stack = [0u32; STACK];
        let mut entry = [0.0f64; STACK];
        let mut top = 0;
        if let Some(t) = enter(&self.nodes[0], &o, &inv, limit) {
            entry[0] = t;
            top = 1;
        }
        while top > 0 {
            top -= 1;
            let (index, t_node) = (stack[top], entry[top]);
            if t_node > limit {
                continue;
            }
            let node = &self.nodes[index as usize];
            if node.count > 0 {
                let items = &self.order[node.first as usize..(node.first + node.count) as usize];
                for &k in items {
                    let (s, c) = &self.solids[k as usize];
                    if let Some((t, n)) = cast_solid(s, c, origin, dir, limit) {
                        let k = k as usize;
                        let better = match best {
                            None => true,
                            Some((j, u, _)) => t < u || (t == u && k < j),
                        };
                        if better {
                            best = Some((k, t, n));
                            limit = t;
                        }
                    }
                }
                continue;
            }
            let (a, b) = (node.first, node.first + 1);
            let ta = enter(&self.nodes[a as usize], &o, &inv, limit);
            let tb = enter(&self.nodes[b as usize], &o, &inv, limit);
            // The farther child below the nearer, so the nearer goes first.
            let mut push = |i: u32, t: f64| {
                stack[top] = i;
                entry[top] = t;
                top += 1;
            };
            match (ta, tb) {
                (Some(x), Some(y)) if x <= y => {
                    push(b, y);
                    push(a, x);
                }
                (Some(x), Some(y)) => {
                    push(a, x);
                    push(b, y);
                }
                (Some(x), None) => push(a, x),
                (None, Some(y)) => push(b, y),
                (None, None) => {}
            }
        }
        best
    }
}

/// Where the ray enters `node`'s box (0 from inside), if by `max_m`.
/// Slab test on the inverse direction; an axis the ray runs along gives
/// infinities, or NaN on the box's face, which `min`/`max` pass over (the
/// box then counts as entered: conservative).
fn enter(node: &Node, o: &[f64; 3], inv: &[f64; 3], max_m: f64) -> Option<f64> {
    let mut lo = 0.0f64;
    let mut hi = max_m;
    for axis in 0..3 {
        let t1 = (node.min[axis] - o[axis]) * inv[axis];
        let t2 = (node.max[axis] - o[axis]) * inv[axis];
        lo = lo.max(t1.min(t2));
        hi = hi.min(t1.max(t2));
    }
    // Slack for rounding (the solids' own casts round otherwise): a ray
    // along a face must not lose the box, nor a box its turn.
    let slack = 1e-12 * (1.0 + hi.abs());
    (lo <= hi + slack).then_some(lo - slack)
}

/// Builds the subtree of `nodes[at]` (at `depth`) over `order[first..]` of
/// its length (the slice given), recursively.
fn build(
    nodes: &mut Vec<Node>,
    at: usize,
    order: &mut [u32],
    first: usize,
    boxes: &[([f64; 3], [f64; 3])],
    depth: usize,
) {
    let mut min = [f64::INFINITY; 3];
    let mut max = [f64::NEG_INFINITY; 3];
    let mut cmin = [f64::INFINITY; 3];
    let mut cmax = [f64::NEG_INFINITY; 3];
    for &k in order.iter() {
        let (lo, hi) = &boxes[k as usize];
        for a in 0..3 {
            min[a] = min[a].min(lo[a]);
            max[a] = max[a].max(hi[a]);
            let c = 0.5 * (lo[a] + hi[a]);
            cmin[a] = cmin[a].min(c);
            cmax[a] = cmax[a].max(c);
        }
    }
    if order.len() <= LEAF {
        nodes[at] = Node {
            min,
            max,
            first: first as u32,
            count: order.len() as u32,
        };
        return;
    }
    let sah = if depth < MEDIAN_FROM {
        sah_split(order, boxes, &cmin, &cmax)
    } else {
        None
    };
    let mid = sah.unwrap_or_else(|| {
        // Deep, or no split of the bins separates them: halves at the
        // median centre along the widest axis (ties by index).
        let axis = (0..3)
            .max_by(|&a, &b| (cmax[a] - cmin[a]).total_cmp(&(cmax[b] - cmin[b])))
            .unwrap_or(0);
        let key = |k: &u32| {
            let (lo, hi) = &boxes[*k as usize];
            lo[axis] + hi[axis]
        };
        order.sort_unstable_by(|a, b| key(a).total_cmp(&key(b)).then(a.cmp(b)));
        order.len() / 2
    });
    let child = nodes.len();
    let blank = Node {
        min: [0.0; 3],
        max: [0.0; 3],
        first: 0,
        count: 0,
    };
    nodes.push(blank);
    nodes.push(blank);
    nodes[at] = Node {
        min,
        max,
        first: child as u32,
        count: 0,
    };
    let (left, right) = order.split_at_mut(mid);
    build(nodes, child, left, first, boxes, depth + 1);
    build(nodes, child + 1, right, first + mid, boxes, depth + 1);
}

/// Centre bins per axis for the surface-area heuristic.
const BINS: usize = 16;

/// Half the surface area of a box (the heuristic's relative cost of
/// entering it).
fn area(min: &[f64; 3], max: &[f64; 3]) -> f64 {
    let d = [max[0] - min[0], max[1] - min[1], max[2] - min[2]];
    d[0] * d[1] + d[1] * d[2] + d[2] * d[0]
}

/// Partitions `order` into the two sides of its cheapest binned split
/// (count times area, summed over both sides) and returns the left
/// side's length; `None` when every centre falls in one bin.
fn sah_split(
    order: &mut [u32],
    boxes: &[([f64; 3], [f64; 3])],
    cmin: &[f64; 3],
    cmax: &[f64; 3],
) -> Option<usize> {
    let centre = |k: u32, a: usize| {
        let (lo, hi) = &boxes[k as usize];
        0.5 * (lo[a] + hi[a])
    };
    let bin = |c: f64, a: usize| {
        let f = (c - cmin[a]) / (cmax[a] - cmin[a]);
        ((f * BINS as f64) as usize).min(BINS - 1)
    };
    let mut best: Option<(f64, usize, usize)> = None;
    for a in 0..3 {
        if cmax[a] <= cmin[a] || cmax[a].is_nan() || cmin[a].is_nan() {
            continue;
        }
        let mut count = [0usize; BINS];
        let mut lo = [[f64::INFINITY; 3]; BINS];
        let mut hi = [[f64::NEG_INFINITY; 3]; BINS];
        for &k in order.iter() {
            let b = bin(centre(k, a), a);
            count[b] += 1;
            let (l, h) = &boxes[k as usize];
            for i in 0..3 {
                lo[b][i] = lo[b][i].min(l[i]);
                hi[b][i] = hi[b][i].max(h[i]);
            }
        }
        // Left sides' costs, then the right sides' swept from the end.
        let mut left = [0.0f64; BINS];
        let (mut n, mut l, mut h) = (0usize, [f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for b in 0..BINS - 1 {
            n += count[b];
            for i in 0..3 {
                l[i] = l[i].min(lo[b][i]);
                h[i] = h[i].max(hi[b][i]);
            }
            left[b] = if n == 0 { 0.0 } else { n as f64 * area(&l, &h) };
        }
        let (mut n, mut l, mut h) = (0usize, [f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for b in (1..BINS).rev() {
            n += count[b];
            for i in 0..3 {
                l[i] = l[i].min(lo[b][i]);
                h[i] = h[i].max(hi[b][i]);
            }
            let right = if n == 0 { 0.0 } else { n as f64 * area(&l, &h) };
            // Split after bin b - 1: both sides must hold something.
            let nl = order.len() - n;
            if nl > 0 && n > 0 {
                let cost = left[b - 1] + right;
                if best.is_none_or(|(c, _, _)| cost < c) {
                    best = Some((cost, a, b));
                }
            }
        }
    }
    let (_, a, b) = best?;
    // Stable partition, so the tree does not depend on a sort's order.
    let (mut l, mut r): (Vec<u32>, Vec<u32>) =
        order.iter().partition(|&&k| bin(centre(k, a), a) < b);
    let mid = l.len();
    l.append(&mut r);
    order.copy_from_slice(&l);
    Some(mid)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    fn solids(seed: u64, n: usize) -> Vec<(Solid, Point3<f64>)> {
        let mut rng = Rng::new(seed);
        (0..n)
            .map(|i| {
                let c = Point3::new(rng.unit() * 400.0, rng.unit() * 400.0, rng.unit() * 30.0);
                let s = match i % 3 {
                    0 => Solid::Box {
                        half: Vector3::new(
                            1.0 + rng.unit() * 20.0,
                            1.0 + rng.unit() * 20.0,
                            1.0 + rng.unit() * 50.0,
                        ),
                    },
                    1 => Solid::Cylinder {
                        radius: 0.3 + rng.unit() * 3.0,
                        half_height: 1.0 + rng.unit() * 8.0,
                    },
                    _ => Solid::Ball {
                        radius: 0.5 + rng.unit() * 4.0,
                    },
                };
                (s, c)
            })
            .collect()
    }

    /// Every object tried in turn: the nearest entry, lowest index on ties.
    fn brute(
        all: &[(Solid, Point3<f64>)],
        o: &Point3<f64>,
        d: &Vector3<f64>,
        max_m: f64,
    ) -> Option<(usize, f64, Vector3<f64>)> {
        let mut best: Option<(usize, f64, Vector3<f64>)> = None;
        for (k, (s, c)) in all.iter().enumerate() {
            if let Some((t, n)) = cast_solid(s, c, o, d, max_m)
                && best.is_none_or(|(_, u, _)| t < u)
            {
                best = Some((k, t, n));
            }
        }
        best
    }

    #[test]
    fn finds_what_trying_every_object_finds() {
        for (seed, n) in [(1, 0), (2, 1), (3, 5), (4, 300)] {
            let all = solids(seed, n);
            let tree = RayTree::new(all.clone());
            let mut rng = Rng::new(seed + 100);
            for _ in 0..4000 {
                let o = Point3::new(
                    rng.unit() * 400.0,
                    rng.unit() * 400.0,
                    1.0 + rng.unit() * 80.0,
                );
                let mut d = Vector3::new(rng.unit() - 0.5, rng.unit() - 0.5, rng.unit() - 0.7);
                // Axis-aligned rays too: the slab test's infinities.
                match rng.below(8) {
                    0 => d = Vector3::x(),
                    1 => d = -Vector3::z(),
                    2 => d.y = 0.0,
                    _ => {}
                }
                let d = d.normalize();
                assert_eq!(
                    tree.cast(&o, &d, 300.0),
                    brute(&all, &o, &d, 300.0),
                    "seed {seed} {o:?} {d:?}"
                );
            }
        }
    }
}
