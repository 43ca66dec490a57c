#!/usr/bin/env python3
"""Sliding-window step, side by side: GTSAM 4.3's IncrementalFixedLagSmoother against
`fgrcl bench-window`, on the synthetic team problems, same machine, run alternately.

Usage (from the repository root, after `cargo build --release -p fgrcl-app`):
    python3 -m venv .venv-gtsam && .venv-gtsam/bin/pip install gtsam==4.3.0
    .venv-gtsam/bin/python bench/window_gtsam.py [--rounds 3] [--problems N3_K200,N10_K200]

One update per time step with every robot's new pose and the step's factors (priors,
odometry, ranges); new poses start at the previous estimate composed with the odometry.
GTSAM: smoother lag 0.5 s at 20 Hz (10 steps), the time of `update()` plus reading back the
newest poses (its update defers part of the work to `calculateEstimate`), as in ANCHORS.md.
fgrcl: window of 10 steps, its own per-update wall time, as the batch window (one Gauss-Newton
iteration per step) and as the incremental smoother (defaults: iSAM2's relinearisation policy,
threshold 0.1 checked every 10th update, like GTSAM's defaults here). Median and p99 over the
steps after the window is full, pooled over the rounds (fgrcl: median of the rounds' figures).
Accuracy: position RMSE against the ground truth of the newest poses right after their update
and of every pose at its last update in the window.
"""
import argparse
import json
import os
import subprocess
import time

import numpy as np
import gtsam

from compare_gtsam import PROBLEMS, FGRCL, swap_tr, upper


def parse(path, k_steps):
    """Per step: new keys with their recorded initial pose, factors, odometry (prev, new, z)."""
    steps = [dict(values={}, factors=[], odometry=[]) for _ in range(k_steps)]
    step_of = lambda key: key % k_steps
    for line in open(path):
        t = line.split()
        if not t or t[0].startswith("#"):
            continue
        if t[0] == "VERTEX_SE3:QUAT":
            k = int(t[1])
            x, y, z, qx, qy, qz, qw = map(float, t[2:9])
            steps[step_of(k)]["values"][k] = gtsam.Pose3(gtsam.Rot3.Quaternion(qw, qx, qy, qz), gtsam.Point3(x, y, z))
        elif t[0] in ("EDGE_SE3:QUAT", "PRIOR_SE3:QUAT"):
            edge = t[0] == "EDGE_SE3:QUAT"
            keys = [int(t[1]), int(t[2])] if edge else [int(t[1])]
            o = 3 if edge else 2
            x, y, z, qx, qy, qz, qw = map(float, t[o:o + 7])
            pose = gtsam.Pose3(gtsam.Rot3.Quaternion(qw, qx, qy, qz), gtsam.Point3(x, y, z))
            noise = gtsam.noiseModel.Gaussian.Information(swap_tr(upper(6, list(map(float, t[o + 7:o + 28])))))
            s = max(step_of(k) for k in keys)
            if edge:
                steps[s]["factors"].append(gtsam.BetweenFactorPose3(keys[0], keys[1], pose, noise))
                steps[s]["odometry"].append((keys[0], keys[1], pose))
            else:
                steps[s]["factors"].append(gtsam.PriorFactorPose3(keys[0], pose, noise))
        elif t[0] == "EDGE_RANGE":
            a, b = int(t[1]), int(t[2])
            noise = gtsam.noiseModel.Isotropic.Sigma(1, float(t[4]))
            steps[max(step_of(a), step_of(b))]["factors"].append(gtsam.RangeFactorPose3(a, b, float(t[3]), noise))
    return steps


def run_gtsam(steps, lag_steps, dt=0.05):
    smoother = gtsam.IncrementalFixedLagSmoother(lag_steps * dt)
    estimate = {}
    filtered = {}
    times = []
    for i, st in enumerate(steps):
        values = gtsam.Values()
        stamps = gtsam.FixedLagSmootherKeyTimestampMap()
        new = dict(st["values"])
        for prev, k, z in st["odometry"]:
            if prev in estimate and k in new:
                new[k] = estimate[prev].compose(z)
        graph = gtsam.NonlinearFactorGraph()
        for f in st["factors"]:
            graph.add(f)
        for k, p in new.items():
            values.insert(k, p)
            stamps.insert((k, i * dt))
        t0 = time.perf_counter()
        smoother.update(graph, values, stamps)
        result = smoother.calculateEstimate()
        for k in new:
            estimate[k] = result.atPose3(k)
        times.append(time.perf_counter() - t0)
        for k in new:
            filtered[k] = estimate[k].translation()
        for k in result.keys():
            estimate[k] = result.atPose3(k)
    return times, filtered, {k: p.translation() for k, p in estimate.items()}


def truth(path):
    out = {}
    for line in open(path):
        t = line.split()
        if t and t[0] == "VERTEX_SE3:QUAT":
            out[int(t[1])] = np.array(list(map(float, t[2:5])))
    return out


def rmse(est, gt):
    e = [np.sum((p - gt[k]) ** 2) for k, p in est.items() if k in gt]
    return float(np.sqrt(np.mean(e)))


def run_fgrcl(path, window, smoother):
    settings = '{"max_iterations":1}' if smoother == "batch" else "{}"
    out = subprocess.run(
        [FGRCL, "bench-window", "--input", path, "--ground-truth", path.replace(".g2o", "_gt.g2o"),
         "--window", str(window), "--smoother", smoother, "--settings", settings, "--repeats", "1", "--json"],
        check=True, capture_output=True, text=True).stdout
    return json.loads(out)


def pct(xs, q):
    xs = sorted(xs)
    i = min(max(int(np.ceil(q * len(xs))), 1), len(xs)) - 1
    return xs[i]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--window", type=int, default=10)
    ap.add_argument("--problems", default="N3_K200,N10_K200")
    a = ap.parse_args()
    print("| problem | method | per-update median | per-update p99 | RMSE newest | RMSE end of lag |")
    print("|---|---|---|---|---|---|")
    for name in a.problems.split(","):
        path = os.path.join(PROBLEMS, f"multirobot_{name}.g2o")
        k_steps = int(name.split("_K")[1])
        steps = parse(path, k_steps)
        gt = truth(path.replace(".g2o", "_gt.g2o"))
        g = []
        runs = {"batch": [], "incremental": []}
        for _ in range(a.rounds):
            t, filt, smooth = run_gtsam(steps, a.window)
            g += t[a.window:]
            for sm in runs:
                runs[sm].append(run_fgrcl(path, a.window, sm))
        gm, gp = 1e3 * pct(g, 0.5), 1e3 * pct(g, 0.99)
        print(f"| {name} | GTSAM 4.3 IncrementalFixedLagSmoother | {gm:.3f} ms | {gp:.3f} ms "
              f"| {rmse(filt, gt):.3f} m | {rmse(smooth, gt):.3f} m |")
        for sm, label in (("batch", "fgrcl batch window, 1 GN iteration"),
                          ("incremental", "fgrcl incremental smoother")):
            d = runs[sm]
            fm = float(np.median([x["steady_median_ms"] for x in d]))
            fp = float(np.median([x["steady_p99_ms"] for x in d]))
            print(f"| {name} | {label} | {fm:.3f} ms ({gm / fm:.2f}x) | {fp:.3f} ms ({gp / fp:.2f}x) "
                  f"| {d[0]['filtered_rmse_m']:.3f} m | {d[0]['smoothed_rmse_m']:.3f} m |")


if __name__ == "__main__":
    main()
