#!/usr/bin/env python3
"""Side-by-side: GTSAM 4.3 (Python wheel) against `fgrcl solve`, same files, same machine.

Usage (from the repository root, after `cargo build --release -p fgrcl-app`):
    python3 -m venv .venv-gtsam && .venv-gtsam/bin/pip install gtsam==4.3.0
    .venv-gtsam/bin/python bench/compare_gtsam.py [--repeats 5] [--problems a,b,...]

Times are the optimize call alone (GTSAM: LevenbergMarquardtOptimizer.optimize(); fgrcl: the
report's solve_seconds, which excludes file parsing), median and minimum of the repeats, run
alternately so both see the same machine load. Costs are each library's own final error on
the same factors (½ Σ ‖whitened residual‖², SE(3) log chart). GTSAM runs with its default LM
parameters; fgrcl with its defaults (which follow GTSAM's).
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import time

import numpy as np
import gtsam

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PROBLEMS = os.environ.get("FG_PROBLEMS", os.path.join(ROOT, "data", "problems"))
FGRCL = os.path.join(ROOT, "target", "release", "fgrcl")

DEFAULT = [
    "pose3example_prior", "sphere2500_odom_init", "sphere2500_chordal_init", "w20000_init",
    "multirobot_N3_K200", "multirobot_N10_K200", "multirobot_N3_K2000", "multirobot_N50_K200",
]


def upper(n, v):
    m = np.zeros((n, n))
    k = 0
    for i in range(n):
        for j in range(i, n):
            m[i, j] = m[j, i] = v[k]
            k += 1
    return m


def swap_tr(m):
    p = [3, 4, 5, 0, 1, 2]
    return m[np.ix_(p, p)]


def load(path):
    is3d = any(l.startswith("VERTEX_SE3") for l in open(path))
    graph, initial = gtsam.readG2o(path, is3d)
    for line in open(path):
        t = line.split()
        if not t:
            continue
        if t[0] == "PRIOR_SE3:QUAT":
            x, y, z, qx, qy, qz, qw = map(float, t[2:9])
            pose = gtsam.Pose3(gtsam.Rot3.Quaternion(qw, qx, qy, qz), gtsam.Point3(x, y, z))
            info = swap_tr(upper(6, list(map(float, t[9:30]))))
            graph.add(gtsam.PriorFactorPose3(int(t[1]), pose, gtsam.noiseModel.Gaussian.Information(info)))
        elif t[0] == "PRIOR_SE2":
            x, y, th = map(float, t[2:5])
            info = upper(3, list(map(float, t[5:11])))
            graph.add(gtsam.PriorFactorPose2(int(t[1]), gtsam.Pose2(x, y, th), gtsam.noiseModel.Gaussian.Information(info)))
        elif t[0] == "EDGE_RANGE":
            noise = gtsam.noiseModel.Isotropic.Sigma(1, float(t[4]))
            if is3d:
                graph.add(gtsam.RangeFactorPose3(int(t[1]), int(t[2]), float(t[3]), noise))
            else:
                graph.add(gtsam.RangeFactorPose2(int(t[1]), int(t[2]), float(t[3]), noise))
    return graph, initial


def run_gtsam(path):
    graph, initial = load(path)
    params = gtsam.LevenbergMarquardtParams()
    opt = gtsam.LevenbergMarquardtOptimizer(graph, initial, params)
    t0 = time.perf_counter()
    result = opt.optimize()
    dt = time.perf_counter() - t0
    return dt, graph.error(initial), graph.error(result), opt.iterations()


def run_fgrcl(path):
    out = subprocess.run([FGRCL, "solve", "--input", path, "--json"], check=True, capture_output=True, text=True).stdout
    d = json.loads(out)
    return d["solve_seconds"], d["initial_cost"], d["final_cost"], d["iterations"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--problems", default=",".join(DEFAULT))
    ap.add_argument("--json", help="also write the rows to this file")
    a = ap.parse_args()
    rows = []
    print(f"| problem | library | iterations | initial cost | final cost | median s | min s | speed-up (median) |")
    print(f"|---|---|---|---|---|---|---|---|")
    for name in a.problems.split(","):
        path = os.path.join(PROBLEMS, name + ".g2o")
        g, f = [], []
        for _ in range(a.repeats):
            g.append(run_gtsam(path))
            f.append(run_fgrcl(path))
        gm, fm = statistics.median(x[0] for x in g), statistics.median(x[0] for x in f)
        for lib, runs, med in (("GTSAM 4.3 LM", g, gm), ("fgrcl LM", f, fm)):
            t, c0, c1, it = runs[0]
            mn = min(x[0] for x in runs)
            sp = f"{gm / med:.2f}x" if lib.startswith("fgrcl") else ""
            print(f"| {name} | {lib} | {it} | {c0:.6f} | {c1:.6f} | {med:.4f} | {mn:.4f} | {sp} |")
            rows.append(dict(problem=name, library=lib, iterations=it, initial_cost=c0, final_cost=c1, median_s=med, min_s=mn))
        sys.stdout.flush()
    if a.json:
        json.dump(rows, open(a.json, "w"), indent=1)


if __name__ == "__main__":
    main()
