#!/usr/bin/env python3
"""Deterministic synthetic pose graphs in g2o format, for the scale benchmark (`bench/scale.py`).

Usage (numpy needed; the GTSAM venv has it):
    python3 -m venv .venv-gtsam && .venv-gtsam/bin/pip install gtsam==4.3.0
    .venv-gtsam/bin/python bench/gen_posegraph.py --kind chain2d --poses 100000 --out /tmp/c2.g2o

Kinds:
  chain2d, chain3d  N poses along a smooth random walk (1 m forward per step, small yaw changes;
                    in 3-D also a small oscillating pitch and roll, hence z), odometry edges
                    i-1 -> i, and for each pose i with probability 0.1 a local loop closure
                    i-k -> i, k uniform in [2, 20] (bandwidth <= 20, so the fill stays linear).
                    Initial values: dead reckoning along the noisy odometry.
  star2d, star3d    a hub pose 0 and N-1 leaves uniformly within 50 m, each with one edge hub ->
                    leaf (N-1 edges: `--poses 100001` is a star of 10^5 edges). Initial values:
                    the truth perturbed by 0.5 m and 0.1 rad (hub included).
Every measurement is the true relative pose perturbed by the noise its (diagonal) information
states: sigma_t (m, per axis) and sigma_r (rad, per axis; 3-D: R_meas = R_true Exp(w)).
Formats: `VERTEX_SE2 id x y th`, `EDGE_SE2 a b dx dy dth I11 I12 I13 I22 I23 I33`,
`VERTEX_SE3:QUAT id x y z qx qy qz qw`, `EDGE_SE3:QUAT a b dx dy dz qx qy qz qw` + the 21-entry
upper triangle (row-major) of the 6x6 information in (tx ty tz rx ry rz) order. No priors: the
solvers fix the gauge themselves. Numbers are written with repr (shortest round-trip).
"""
import argparse
import time

import numpy as np

# ---- quaternions, (..., 4) arrays in (x, y, z, w) order --------------------------------------


def qmul(a, b):
    av, aw, bv, bw = a[..., :3], a[..., 3:], b[..., :3], b[..., 3:]
    return np.concatenate([aw * bv + bw * av + np.cross(av, bv),
                           aw * bw - np.sum(av * bv, axis=-1, keepdims=True)], axis=-1)


def qconj(q):
    return q * np.array([-1.0, -1.0, -1.0, 1.0])


def qrot(q, v):
    u, w = q[..., :3], q[..., 3:]
    c = np.cross(u, v)
    return v + 2.0 * (w * c + np.cross(u, c))


def qexp(w):
    """Rotation vector -> unit quaternion."""
    th = np.linalg.norm(w, axis=-1, keepdims=True)
    s = np.where(th > 1e-12, np.sin(th / 2) / np.where(th > 1e-12, th, 1.0), 0.5)
    return np.concatenate([s * w, np.cos(th / 2)], axis=-1)


def qaxis(angle, axis):
    w = np.zeros(angle.shape + (3,))
    w[..., axis] = angle
    return qexp(w)


def qscan(q):
    """Inclusive prefix products q0, q0 q1, q0 q1 q2, ... (Hillis-Steele, vectorised)."""
    q, d = q.copy(), 1
    while d < len(q):
        q[d:] = qmul(q[:-d], q[d:])
        d *= 2
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def wrap(th):
    return np.arctan2(np.sin(th), np.cos(th))

# ---- graphs: returns (initial values (N, 3|7), edges a, b, measurements (M, 3|7)) -------------


def relative(dim, xa, xb):
    if dim == 2:
        c, s, d = np.cos(xa[:, 2]), np.sin(xa[:, 2]), xb[:, :2] - xa[:, :2]
        return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], wrap(xb[:, 2] - xa[:, 2])], 1)
    qa = qconj(xa[:, 3:])
    return np.concatenate([qrot(qa, xb[:, :3] - xa[:, :3]), qmul(qa, xb[:, 3:])], 1)


def perturb(dim, rng, z, st, sr):
    if dim == 2:
        e = rng.normal(0, 1, z.shape) * [st, st, sr]
        return np.column_stack([z[:, :2] + e[:, :2], wrap(z[:, 2] + e[:, 2])])
    return np.concatenate([z[:, :3] + rng.normal(0, st, (len(z), 3)),
                           qmul(z[:, 3:], qexp(rng.normal(0, sr, (len(z), 3))))], 1)


def chain(dim, n, rng, st, sr):
    i = np.arange(n)
    yaw = np.concatenate([[0.0], np.cumsum(rng.normal(0, 0.1, n - 1))])
    if dim == 2:
        xy = np.concatenate([[[0.0, 0.0]], np.cumsum(np.stack([np.cos(yaw), np.sin(yaw)], 1)[:-1], 0)])
        truth = np.column_stack([xy, wrap(yaw)])
    else:
        pitch = 0.05 * np.sin(np.cumsum(rng.normal(0.02, 0.01, n)))
        roll = 0.05 * np.sin(np.cumsum(rng.normal(0.03, 0.01, n)))
        q = qmul(qmul(qaxis(yaw, 2), qaxis(pitch, 1)), qaxis(roll, 0))
        step = qrot(q, np.array([1.0, 0.0, 0.0]))
        truth = np.concatenate([np.concatenate([np.zeros((1, 3)), np.cumsum(step[:-1], 0)]), q], 1)
    lc = (rng.random(n) < 0.1)
    k = rng.integers(2, 21, n)
    lc &= i - k >= 0
    a = np.concatenate([i[:-1], (i - k)[lc]])
    b = np.concatenate([i[1:], i[lc]])
    z = perturb(dim, rng, relative(dim, truth[a], truth[b]), st, sr)
    odo = z[: n - 1]  # dead reckoning from the noisy odometry
    if dim == 2:
        th = np.concatenate([[0.0], np.cumsum(odo[:, 2])])
        c, s = np.cos(th[:-1]), np.sin(th[:-1])
        d = np.stack([c * odo[:, 0] - s * odo[:, 1], s * odo[:, 0] + c * odo[:, 1]], 1)
        init = np.column_stack([np.concatenate([[[0.0, 0.0]], np.cumsum(d, 0)]), wrap(th)])
    else:
        q = np.concatenate([[[0.0, 0.0, 0.0, 1.0]], qscan(odo[:, 3:])])
        p = np.concatenate([np.zeros((1, 3)), np.cumsum(qrot(q[:-1], odo[:, :3]), 0)])
        init = np.concatenate([p, q], 1)
    return init, a, b, z


def star(dim, n, rng, st, sr):
    if dim == 2:
        r, phi = 50 * np.sqrt(rng.random(n)), rng.uniform(-np.pi, np.pi, n)
        truth = np.stack([r * np.cos(phi), r * np.sin(phi), rng.uniform(-np.pi, np.pi, n)], 1)
    else:
        d = rng.normal(size=(n, 3))
        d *= (50 * rng.random((n, 1)) ** (1 / 3)) / np.linalg.norm(d, axis=1, keepdims=True)
        q = rng.normal(size=(n, 4))
        truth = np.concatenate([d, q / np.linalg.norm(q, axis=1, keepdims=True)], 1)
    truth[0] = [0.0, 0.0, 0.0] if dim == 2 else [0, 0, 0, 0, 0, 0, 1.0]  # the hub
    a, b = np.zeros(n - 1, dtype=int), np.arange(1, n)
    z = perturb(dim, rng, relative(dim, truth[a], truth[b]), st, sr)
    return perturb(dim, rng, truth, 0.5, 0.1), a, b, z

# ---- output --------------------------------------------------------------------------------


def write_g2o(path, dim, init, a, b, z, st, sr):
    if dim == 2:
        vfmt, efmt = "VERTEX_SE2 %d %r %r %r\n", "EDGE_SE2 %d %d %r %r %r"
        info = [1 / st**2, 0, 0, 1 / st**2, 0, 1 / sr**2]
    else:
        init = init.copy(); z = z.copy()
        for m in (init, z):  # canonical sign: qw >= 0
            m[:, 3:] *= np.where(m[:, 6:7] < 0, -1.0, 1.0)
        vfmt, efmt = "VERTEX_SE3:QUAT %d" + " %r" * 7 + "\n", "EDGE_SE3:QUAT %d %d" + " %r" * 7
        omega = np.diag([1 / st**2] * 3 + [1 / sr**2] * 3)
        info = [omega[r, c] for r in range(6) for c in range(r, 6)]
    tail = " " + " ".join(repr(float("%.12g" % v)) for v in info) + "\n"
    chunk = 100_000
    with open(path, "w") as f:
        for s in range(0, len(init), chunk):
            f.writelines([vfmt % (j, *r) for j, r in zip(range(s, s + chunk), init[s:s + chunk].tolist())])
        for s in range(0, len(a), chunk):
            rows = zip(a[s:s + chunk].tolist(), b[s:s + chunk].tolist(), z[s:s + chunk].tolist())
            f.writelines([efmt % (i, j, *r) + tail for i, j, r in rows])
    return len(init), len(a)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--kind", required=True, choices=["chain2d", "chain3d", "star2d", "star3d"])
    ap.add_argument("--poses", type=int, required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--sigma-t", type=float, default=0.05, help="m, per axis")
    ap.add_argument("--sigma-r", type=float, default=0.01, help="rad, per axis")
    o = ap.parse_args()
    t0 = time.perf_counter()
    rng = np.random.default_rng(o.seed)
    dim = 2 if o.kind.endswith("2d") else 3
    make = chain if o.kind.startswith("chain") else star
    g = make(dim, o.poses, rng, o.sigma_t, o.sigma_r)
    t1 = time.perf_counter()
    nv, ne = write_g2o(o.out, dim, *g, o.sigma_t, o.sigma_r)
    t2 = time.perf_counter()
    print(f"{o.out}: {o.kind}, {nv} poses, {ne} edges (generated {t1 - t0:.2f} s, written {t2 - t1:.2f} s)")


if __name__ == "__main__":
    main()
