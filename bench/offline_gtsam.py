"""An offline reference: the centralized batch problem of a run (`fgrcl graph`: the same
keyframes, measurements and noise as the online estimators, identities known) solved by GTSAM
4.3 (iSAM2 keyframe by keyframe, then Levenberg-Marquardt over the whole run), with the same
metrics as fgrcl's summary, side by side with fgrcl's online TUM files of the same run.

    python3 -m venv .venv-gtsam && .venv-gtsam/bin/pip install gtsam==4.3.0
    target/release/fgrcl graph --config configs/mrclam.toml --out mrclam-graph.json
    target/release/fgrcl run --config configs/mrclam.toml --out mrclam-run
    .venv-gtsam/bin/python bench/offline_gtsam.py --graph mrclam-graph.json \
        --online mrclam-run/runs/run/seed1 [--out DIR]

Metrics per robot: position ARMSE, heading ARMSE (deg), and the formation RMSE (at each
keyframe the team's positions rigidly aligned, rotation and translation, to that keyframe's
ground truth). Rows: fgrcl's online and fixed-lag estimates (`robotR_estimate.tum`,
`robotR_smoothed.tum`), GTSAM's filter (iSAM2's estimate of each keyframe right after that
keyframe's update: a centralized filter with every measurement, the bound for an online
estimate) and its smoother (LM over the whole run). `--out` writes the offline estimates as `robotR_offline.tum`.
"""
import argparse
import json
import math
import os
import time

import gtsam
import numpy as np


def X(r, k):
    return gtsam.symbol(chr(ord("a") + r), k)


def cov(u):
    return np.array([[u[0], u[1], u[2]], [u[1], u[3], u[4]], [u[2], u[4], u[5]]])


def build(g):
    """Factors by keyframe: every factor whose newest keyframe is k."""
    by_k = [gtsam.NonlinearFactorGraph() for _ in g["times"]]
    n = g["robots"]
    for r in range(n):
        s = g["start_sigmas"]
        by_k[0].add(gtsam.PriorFactorPose2(X(r, 0), gtsam.Pose2(*g["start"][r]),
                                           gtsam.noiseModel.Diagonal.Sigmas(np.array(s))))
    for o in g["odometry"]:
        noise = gtsam.noiseModel.Gaussian.Covariance(cov(o["cov"]))
        by_k[o["k"]].add(gtsam.BetweenFactorPose2(X(o["robot"], o["k"] - 1), X(o["robot"], o["k"]),
                                                  gtsam.Pose2(*o["z"]), noise))
    uwb = gtsam.noiseModel.Isotropic.Sigma(1, g["uwb_sigma"])
    for x in g["ranges"]:
        by_k[x["k"]].add(gtsam.RangeFactorPose2(X(x["a"], x["k"]), X(x["b"], x["k"]), x["range"], uwb))
    sig = g["detection_sigmas"]
    kernel = g.get("detection_kernel")

    def robust(base):
        if kernel and kernel.get("type") == "cauchy":
            return gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Cauchy.Create(kernel["k"]), base)
        if kernel and kernel.get("type") == "huber":
            return gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Huber.Create(kernel["k"]), base)
        return base

    for d in g["detections"]:
        a, b = X(d["observer"], d["k"]), X(d["target"], d["k"])
        if d["range"] is not None and len(sig) == 2:
            # fgrcl's order is [range, bearing]; GTSAM's [bearing, range].
            noise = robust(gtsam.noiseModel.Diagonal.Sigmas(np.array([sig[1], sig[0]])))
            by_k[d["k"]].add(gtsam.BearingRangeFactorPose2(a, b, gtsam.Rot2(d["bearing"]), d["range"], noise))
        else:
            noise = robust(gtsam.noiseModel.Isotropic.Sigma(1, sig[-1]))
            by_k[d["k"]].add(gtsam.BearingFactorPose2(a, b, gtsam.Rot2(d["bearing"]), noise))
    return by_k


def solve(g):
    n, K = g["robots"], len(g["times"])
    by_k = build(g)
    odo = {(o["robot"], o["k"]): gtsam.Pose2(*o["z"]) for o in g["odometry"]}
    isam = gtsam.ISAM2(gtsam.ISAM2Params())
    last = [gtsam.Pose2(*g["start"][r]) for r in range(n)]
    everything = gtsam.NonlinearFactorGraph()
    filtered = [[] for _ in range(n)]
    t0 = time.perf_counter()
    for k in range(K):
        v = gtsam.Values()
        for r in range(n):
            p = last[r] if k == 0 else last[r].compose(odo.get((r, k), gtsam.Pose2()))
            v.insert(X(r, k), p)
        isam.update(by_k[k], v)
        est = isam.calculateEstimate()
        last = [est.atPose2(X(r, k)) for r in range(n)]
        for r in range(n):
            filtered[r].append(last[r])
        everything.push_back(by_k[k])
    t_isam = time.perf_counter() - t0
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(100)
    t0 = time.perf_counter()
    lm = gtsam.LevenbergMarquardtOptimizer(everything, isam.calculateEstimate(), params).optimize()
    t_lm = time.perf_counter() - t0
    smoothed = [[lm.atPose2(X(r, k)) for k in range(K)] for r in range(n)]
    return smoothed, filtered, t_isam, t_lm


def wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


def align(pairs):
    """The rotation and translation minimising sum |R e + t - g|^2 (2-D, no scale)."""
    e = np.array([p[0] for p in pairs])
    g = np.array([p[1] for p in pairs])
    ce, cg = e.mean(0), g.mean(0)
    de, dg = e - ce, g - cg
    c = (de * dg).sum()
    s = (de[:, 0] * dg[:, 1] - de[:, 1] * dg[:, 0]).sum()
    th = math.atan2(s, c)
    R = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    return R, cg - R @ ce


def metrics(est, truth):
    """Per robot: position ARMSE, heading ARMSE (deg), formation RMSE; est[r][k] = (x, y, th)."""
    n, K = len(truth), len(truth[0])
    out = []
    form = [[0.0, 0] for _ in range(n)]
    for k in range(K):
        pairs = [(np.array(est[r][k][:2]), np.array(truth[r][k][:2])) for r in range(n)]
        R, t = align(pairs)
        for r, (e, g) in enumerate(pairs):
            form[r][0] += float(np.sum((R @ e + t - g) ** 2))
            form[r][1] += 1
    for r in range(n):
        pe = [(est[r][k][0] - truth[r][k][0]) ** 2 + (est[r][k][1] - truth[r][k][1]) ** 2 for k in range(K)]
        he = [wrap(est[r][k][2] - truth[r][k][2]) ** 2 for k in range(K)]
        out.append((math.sqrt(sum(pe) / K), math.degrees(math.sqrt(sum(he) / K)),
                    math.sqrt(form[r][0] / form[r][1])))
    return out


def read_tum(path):
    rows = []
    for line in open(path):
        v = [float(x) for x in line.split()]
        if len(v) == 8:
            rows.append((v[1], v[2], 2.0 * math.atan2(v[6], v[7])))
    return rows


def write_tum(path, times, poses):
    with open(path, "w") as f:
        for t, p in zip(times, poses):
            th = p.theta()
            f.write(f"{t:.6f} {p.x():.9f} {p.y():.9f} 0 0 0 {math.sin(th / 2):.9f} {math.cos(th / 2):.9f}\n")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--graph", required=True)
    ap.add_argument("--online", help="a run's folder with robotR_estimate.tum (fgrcl run: runs/CASE/seedN)")
    ap.add_argument("--out")
    a = ap.parse_args()
    g = json.load(open(a.graph))
    assert g.get("format") == "fgrcl-graph", "not an `fgrcl graph` file"
    est, filtered, t_isam, t_lm = solve(g)
    truth = g["truth"]

    def xyt(poses):
        return [[(p.x(), p.y(), p.theta()) for p in e] for e in poses]

    offline = metrics(xyt(est), truth)
    print(f"{g['robots']} robots, {len(g['times'])} keyframes, {len(g['odometry'])} odometry, "
          f"{len(g['ranges'])} ranges, {len(g['detections'])} detections (identities known); "
          f"GTSAM iSAM2 {t_isam:.1f} s, then LM {t_lm:.1f} s")
    rows = [("offline filter (GTSAM iSAM2, each keyframe as it arrives)", metrics(xyt(filtered), truth)),
            ("offline (GTSAM iSAM2 + LM)", offline)]
    if a.online:
        for i, (name, file) in enumerate([("online (fgrcl)", "estimate"), ("fixed-lag (fgrcl)", "smoothed")]):
            path = [os.path.join(a.online, f"robot{r}_{file}.tum") for r in range(g["robots"])]
            if not all(os.path.exists(p) for p in path):
                continue
            tum = [read_tum(p) for p in path]
            if all(len(o) == len(truth[r]) for r, o in enumerate(tum)):
                rows.insert(i, (name, metrics(tum, truth)))
            else:
                print(f"{name}: TUM files do not cover every keyframe (a restarted node?): left out")
    print("| estimate | position ARMSE (m) per robot | heading ARMSE (deg) | formation RMSE (m) |")
    print("|---|---|---|---|")
    for name, m in rows:
        print(f"| {name} | " + " / ".join(f"{x[0]:.3f}" for x in m) + " | "
              + " / ".join(f"{x[1]:.1f}" for x in m) + " | " + " / ".join(f"{x[2]:.3f}" for x in m) + " |")
    if a.out:
        os.makedirs(a.out, exist_ok=True)
        for r, e in enumerate(est):
            write_tum(os.path.join(a.out, f"robot{r}_offline.tum"), g["times"], e)


if __name__ == "__main__":
    main()
