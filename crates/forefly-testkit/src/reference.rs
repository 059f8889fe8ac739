//! Literal reference implementations, written straight from the paper's text
//! (appendix A.1 and Algorithm 1) with 0-based indices. They are quadratic on
//! purpose: every `argmin` scans every candidate, and Algorithm 1 recomputes
//! `A_t` from scratch at every step. They share no code with `forefly-anchors`.

use nalgebra::Point3;

fn norm(a: &Point3<f64>, b: &Point3<f64>) -> f64 {
    let (x, y, z) = (b.x - a.x, b.y - a.y, b.z - a.z);
    (x * x + y * y + z * z).sqrt()
}

/// `D_j`, cumulative travelled distance.
pub fn cumulative(p: &[Point3<f64>]) -> Vec<f64> {
    let mut d = vec![0.0; p.len()];
    for j in 1..p.len() {
        d[j] = d[j - 1] + norm(&p[j - 1], &p[j]);
    }
    d
}

/// `alpha_i >= tau_p`, both displacements longer than `min_disp`.
pub fn is_turn(p: &[Point3<f64>], i: usize, tau_p_rad: f64, min_disp: f64) -> bool {
    let (a, b) = (norm(&p[i - 1], &p[i]), norm(&p[i], &p[i + 1]));
    if !(a > min_disp && b > min_disp) {
        return false;
    }
    let v1 = [
        (p[i].x - p[i - 1].x) / a,
        (p[i].y - p[i - 1].y) / a,
        (p[i].z - p[i - 1].z) / a,
    ];
    let v2 = [
        (p[i + 1].x - p[i].x) / b,
        (p[i + 1].y - p[i].y) / b,
        (p[i + 1].z - p[i].z) / b,
    ];
    let dot = v1[0] * v2[0] + v1[1] * v2[1] + v1[2] * v2[2];
    dot.clamp(-1.0, 1.0).acos() >= tau_p_rad
}

/// Coverage anchors of the pair `(u, v)`: literal argmin with earliest ties.
pub fn coverage(d: &[f64], u: usize, v: usize, tau_g: f64) -> Vec<usize> {
    let mut out = Vec::new();
    if v <= u + 1 {
        return out;
    }
    let mut m = 1u64;
    while (m as f64) * tau_g < d[v] - d[u] {
        let target = (m as f64) * tau_g;
        let mut best = u + 1;
        for j in u + 1..v {
            if ((d[j] - d[u]) - target).abs() < ((d[best] - d[u]) - target).abs() {
                best = j;
            }
        }
        out.push(best);
        m += 1;
    }
    out
}

/// The offline anchor set and its parts: `(turns, events, anchors)`.
pub fn offline(
    p: &[Point3<f64>],
    tau_p_deg: f64,
    tau_g: f64,
    min_disp: f64,
) -> (Vec<usize>, Vec<usize>, Vec<usize>) {
    let t_len = p.len();
    let d = cumulative(p);
    let turns: Vec<usize> = (1..t_len.saturating_sub(1))
        .filter(|&i| is_turn(p, i, tau_p_deg.to_radians(), min_disp))
        .collect();
    let mut events = vec![0];
    events.extend(&turns);
    if t_len > 1 {
        events.push(t_len - 1);
    }
    let mut anchors = events.clone();
    for w in events.windows(2) {
        anchors.extend(coverage(&d, w[0], w[1], tau_g));
    }
    anchors.sort_unstable();
    anchors.dedup();
    (turns, events, anchors)
}

/// `kappa_t` for every state (`None` for the last).
pub fn kappas(anchors: &[usize], t_len: usize) -> Vec<Option<usize>> {
    (0..t_len)
        .map(|t| {
            anchors
                .iter()
                .copied()
                .filter(|&a| a > t)
                .min()
                .map(|a| a - t)
        })
        .collect()
}

/// Algorithm 1, recomputed from scratch after each state: `A_t` for every `t`.
pub fn online(p: &[Point3<f64>], tau_p_deg: f64, tau_g: f64, min_disp: f64) -> Vec<Vec<usize>> {
    let mut out = Vec::with_capacity(p.len());
    let mut events = Vec::new();
    for t in 0..p.len() {
        let prefix = &p[..=t];
        let d = cumulative(prefix);
        if t == 0 {
            events.push(0);
        } else if t >= 2 && is_turn(prefix, t - 1, tau_p_deg.to_radians(), min_disp) {
            events.push(t - 1);
        }
        let mut b = events.clone();
        if !b.contains(&t) {
            b.push(t);
        }
        b.sort_unstable();
        let mut a = events.clone();
        for w in b.windows(2) {
            a.extend(coverage(&d, w[0], w[1], tau_g));
        }
        a.sort_unstable();
        a.dedup();
        out.push(a);
    }
    out
}
