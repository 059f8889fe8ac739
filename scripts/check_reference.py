#!/usr/bin/env python3
"""Independent check of `cargo xtask anchors` and `cargo xtask memory-trace`.

A second implementation of the paper's route-critical anchors (appendix A.1)
and Algorithm 1, written literally in plain Python (IEEE doubles, math.sqrt and
math.acos as in Rust), run on trajectories generated here: integer-grid walks
with exact ties and hovering, smooth float flights, and the edge cases (1
state, 2 states, all hover). Every output must agree exactly.

Usage: check_reference.py PATH/TO/xtask-binary [--cases N]
"""

import json
import math
import random
import subprocess
import sys
import tempfile


def cumulative(p):
    d = [0.0] * len(p)
    for j in range(1, len(p)):
        dx, dy, dz = (p[j][k] - p[j - 1][k] for k in range(3))
        d[j] = d[j - 1] + math.sqrt(dx * dx + dy * dy + dz * dz)
    return d


def is_turn(p, i, tau_rad, min_disp):
    a = [p[i][k] - p[i - 1][k] for k in range(3)]
    b = [p[i + 1][k] - p[i][k] for k in range(3)]
    la = math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
    lb = math.sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2])
    if not (la > min_disp and lb > min_disp):
        return False
    va = [x / la for x in a]
    vb = [x / lb for x in b]
    dot = va[0] * vb[0] + va[1] * vb[1] + va[2] * vb[2]
    return math.acos(max(-1.0, min(1.0, dot))) >= tau_rad


def coverage(d, u, v, tau_g):
    out = []
    if v <= u + 1:
        return out
    m = 1
    while m * tau_g < d[v] - d[u]:
        c = m * tau_g
        best = min(range(u + 1, v), key=lambda j: (abs((d[j] - d[u]) - c), j))
        out.append(best)
        m += 1
    return out


def offline(p, deg, tau_g, min_disp=0.0):
    n = len(p)
    d = cumulative(p)
    tau = math.radians(deg)
    turns = [i for i in range(1, n - 1) if is_turn(p, i, tau, min_disp)]
    events = sorted(set([0, n - 1] + turns))
    cov = []
    for u, v in zip(events, events[1:]):
        cov += coverage(d, u, v, tau_g)
    cov = sorted(set(cov))
    anchors = sorted(set(events) | set(cov))
    nxt = [min([a for a in anchors if a > t], default=None) for t in range(n)]
    kappa = [None if a is None else a - t for t, a in enumerate(nxt)]
    return {"turns": turns, "events": events, "coverage": cov, "anchors": anchors,
            "next_anchor": nxt, "kappa": kappa}


def online(p, deg, tau_g, recent, min_disp=0.0):
    tau = math.radians(deg)
    events = []
    steps = []
    for t in range(len(p)):
        d = cumulative(p[: t + 1])
        if t == 0:
            events.append(0)
        elif t >= 2 and is_turn(p, t - 1, tau, min_disp):
            events.append(t - 1)
        b = sorted(set(events) | {t})
        a = set(events)
        for u, v in zip(b, b[1:]):
            a |= set(coverage(d, u, v, tau_g))
        steps.append({"t": t, "recent": list(range(max(0, t + 1 - recent), t + 1)),
                      "route": sorted(a)})
    return {"steps": steps}


def grid_walk(rng, n, max_step, hover):
    p = [[0.0, 0.0, 10.0]]
    axis, sign = 0, 1.0
    for _ in range(n - 1):
        q = list(p[-1])
        if rng.random() >= hover:
            if rng.random() < 0.3:
                axis = rng.choice([0, 0, 1, 1, 2])
                sign = rng.choice([1.0, -1.0])
            q[axis] += sign * rng.randint(1, max_step)
        p.append(q)
    return p


def smooth(rng, n, speed):
    p = [[rng.uniform(-50, 50), rng.uniform(-50, 50), rng.uniform(20, 50)]]
    h = rng.uniform(0, 2 * math.pi)
    for _ in range(n - 1):
        h += rng.uniform(-0.15, 0.15) + (rng.uniform(-1.6, 1.6) if rng.random() < 0.05 else 0.0)
        v = speed * rng.uniform(0.5, 1.5)
        x, y, z = p[-1]
        p.append([x + v * math.cos(h), y + v * math.sin(h), z + rng.uniform(-0.2, 0.2) * v])
    return p


def run(binary, args, positions):
    with tempfile.NamedTemporaryFile("w", suffix=".json", delete=False) as f:
        json.dump({"positions": positions}, f)
        path = f.name
    out = subprocess.run([binary] + args[:1] + ["--input", path] + args[1:],
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout)


def main():
    binary = sys.argv[1]
    cases = int(sys.argv[sys.argv.index("--cases") + 1]) if "--cases" in sys.argv else 60
    rng = random.Random(20261213)
    trajs = [("one state", [[1.0, 2.0, 3.0]]),
             ("two states", [[0.0, 0.0, 0.0], [45.0, 0.0, 0.0]]),
             ("all hover", [[3.0, 3.0, 3.0]] * 25)]
    for i in range(cases):
        trajs.append((f"grid {i}", grid_walk(rng, rng.randint(3, 160), rng.choice([1, 3, 10, 15, 30]),
                                           rng.choice([0.0, 0.2, 0.5]))))
        trajs.append((f"smooth {i}", smooth(rng, rng.randint(3, 160), rng.choice([2.0, 7.5, 31.0]))))
    checked = 0
    for name, p in trajs:
        deg, g, r = rng.choice([(20.0, 30.0, 5), (45.0, 10.0, 3), (90.0, 30.0, 1), (15.0, 7.0, 8)])
        opts = ["--turn-threshold-deg", str(deg), "--coverage-spacing", str(g)]
        want = offline(p, deg, g)
        got = run(binary, ["anchors"] + opts, p)
        if got != want:
            sys.exit(f"MISMATCH anchors on {name} (tau_p={deg}, tau_g={g}):\n got  {got}\n want {want}")
        want = online(p, deg, g, r)
        got = run(binary, ["memory-trace"] + opts + ["--recent", str(r)], p)
        if got != want:
            sys.exit(f"MISMATCH memory-trace on {name} (tau_p={deg}, tau_g={g}, R={r})")
        checked += 1
    print(f"reference check: {checked} trajectories agree exactly (anchors and memory-trace)")
    print(f"{2 * checked} passed, 0 failed")


if __name__ == "__main__":
    main()
