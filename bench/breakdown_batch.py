"""The outlier breakdown curve of the centralised batch graph (#16), fgrcl and GTSAM side by side.

For each share f of false detections (`source.simulation.false_fraction`; f = 0 is the run
without any false detection), `fgrcl graph --false-detections nearest` writes the simulation's
batch graph: start priors, odometry, UWB ranges, the true detections with their identity, and
every false detection as a bearing factor to the team mate nearest to it in true bearing (the
most plausible wrong identity, so the hardest outlier a data association could make). The same
graph, from the same dead-reckoning start, is solved by

- fgrcl `levenberg-marquardt` and GTSAM `LevenbergMarquardtOptimizer` (no robustness),
- fgrcl `gnc` and GTSAM `GncLMOptimizer`, Geman-McClure and truncated least squares, both
  with the inlier threshold ½ χ²_d(0.99) per factor and the priors, odometry and UWB ranges as
  known inliers (only detections can be outliers),

and the position RMSE against the truth (all robots and keyframes; the start priors fix the
frame) is averaged over the seeds.

    python3 -m venv .venv-bench && .venv-bench/bin/pip install gtsam==4.3.0 WHEEL
    cargo build --release -p fgrcl-app
    .venv-bench/bin/python bench/breakdown_batch.py [--fgrcl target/release/fgrcl] [--seeds 5]

WHEEL is the fgrcl Python package (docs/python.md: `maturin build --release -m python/Cargo.toml`).
"""
import argparse
import json
import math
import os
import subprocess
import tempfile
import time

import fgrcl
import gtsam
import numpy as np

FRACTIONS = [0.0, 0.2, 0.4, 0.6, 0.8, 0.9]


def graph_of(exe, f, seed, a, path):
    src = ["source.simulation.detections_min=0", "source.simulation.detections_max=0"] if f == 0 \
        else [f"source.simulation.false_fraction={f}"]
    sets = src + [f"source.simulation.seed={seed}", f"source.simulation.steps={a.steps}"]
    if a.bearing_sigma:
        sets.append(f"source.simulation.bearing_sigma={a.bearing_sigma}")
    args = [exe, "graph", "--false-detections", "nearest", "--out", path]
    for s in sets:
        args += ["--set", s]
    subprocess.run(args, check=True, stderr=subprocess.DEVNULL)
    return json.load(open(path))


def key(r, k):
    return f"{chr(ord('a') + r)}{k}"


def cov(u):
    return [[u[0], u[1], u[2]], [u[1], u[3], u[4]], [u[2], u[4], u[5]]]


def initial(g):
    """Dead reckoning from the start poses."""
    odo = {(o["robot"], o["k"]): o["z"] for o in g["odometry"]}
    poses = []
    for r in range(g["robots"]):
        p = [g["start"][r]]
        for k in range(1, len(g["times"])):
            a, z = p[-1], odo.get((r, k), [0.0, 0.0, 0.0])
            c, s = math.cos(a[2]), math.sin(a[2])
            p.append([a[0] + c * z[0] - s * z[1], a[1] + s * z[0] + c * z[1], a[2] + z[2]])
        poses.append(p)
    return poses


def fgrcl_problem(g):
    fg = fgrcl.FactorGraph()
    for r, s in enumerate(g["start"]):
        fg.add(fgrcl.Factor("prior_pose2", [key(r, 0)], z=fgrcl.Pose2(*s),
                            config={"noise": fgrcl.diagonal(g["start_sigmas"])}))
    for o in g["odometry"]:
        fg.add(fgrcl.Factor("between_pose2", [key(o["robot"], o["k"] - 1), key(o["robot"], o["k"])],
                            z=fgrcl.Pose2(*o["z"]), config={"noise": fgrcl.covariance(cov(o["cov"]))}))
    for x in g["ranges"]:
        fg.add(fgrcl.Factor("range_pose2", [key(x["a"], x["k"]), key(x["b"], x["k"])], range=x["range"],
                            config={"noise": fgrcl.isotropic(1, g["uwb_sigma"])}))
    for d in g["detections"]:
        fg.add(fgrcl.Factor("bearing_pose2", [key(d["observer"], d["k"]), key(d["target"], d["k"])],
                            bearing=d["bearing"],
                            config={"noise": fgrcl.isotropic(1, g["detection_sigmas"][-1])}))
    values = fgrcl.Values({key(r, k): fgrcl.Pose2(*p) for r, track in enumerate(initial(g))
                           for k, p in enumerate(track)})
    return fg, values


def gtsam_problem(g):
    X = lambda r, k: gtsam.symbol(chr(ord("a") + r), k)
    fg = gtsam.NonlinearFactorGraph()
    for r, s in enumerate(g["start"]):
        fg.add(gtsam.PriorFactorPose2(X(r, 0), gtsam.Pose2(*s),
                                      gtsam.noiseModel.Diagonal.Sigmas(np.array(g["start_sigmas"]))))
    for o in g["odometry"]:
        fg.add(gtsam.BetweenFactorPose2(X(o["robot"], o["k"] - 1), X(o["robot"], o["k"]), gtsam.Pose2(*o["z"]),
                                        gtsam.noiseModel.Gaussian.Covariance(np.array(cov(o["cov"])))))
    uwb = gtsam.noiseModel.Isotropic.Sigma(1, g["uwb_sigma"])
    for x in g["ranges"]:
        fg.add(gtsam.RangeFactorPose2(X(x["a"], x["k"]), X(x["b"], x["k"]), x["range"], uwb))
    det = gtsam.noiseModel.Isotropic.Sigma(1, g["detection_sigmas"][-1])
    for d in g["detections"]:
        fg.add(gtsam.BearingFactorPose2(X(d["observer"], d["k"]), X(d["target"], d["k"]),
                                        gtsam.Rot2(d["bearing"]), det))
    values = gtsam.Values()
    for r, track in enumerate(initial(g)):
        for k, p in enumerate(track):
            values.insert(X(r, k), gtsam.Pose2(*p))
    return fg, values, X


def errors(g, at):
    """Position RMSE and formation RMSE (at each keyframe the team's positions rigidly aligned,
    rotation and translation, to that keyframe's truth), over robots and keyframes."""
    n, K = g["robots"], len(g["times"])
    est = np.array([[at(r, k) for k in range(K)] for r in range(n)])
    tru = np.array([[t[:2] for t in track] for track in g["truth"]])
    pos = math.sqrt(((est - tru) ** 2).sum(-1).mean())
    form = []
    for k in range(K):
        e, t = est[:, k], tru[:, k]
        de, dt = e - e.mean(0), t - t.mean(0)
        th = math.atan2((de[:, 0] * dt[:, 1] - de[:, 1] * dt[:, 0]).sum(), (de * dt).sum())
        R = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
        form.append(((de @ R.T - dt) ** 2).sum(-1))
    return pos, math.sqrt(np.mean(form))


def solve_fgrcl(g, method):
    fg, values = fgrcl_problem(g)
    inliers = ["prior_pose2", "between_pose2", "range_pose2"]
    settings = {} if method == "lm" else {
        "loss": {"gm": "geman_mcclure", "tls": "truncated_least_squares"}[method],
        "known_inlier_kinds": inliers}
    solver = "levenberg-marquardt" if method == "lm" else "gnc"
    t = time.perf_counter()
    res = fgrcl.optimize(fg, values, solver, **settings)
    dt = time.perf_counter() - t
    v = res.values
    return errors(g, lambda r, k: (v[key(r, k)].x, v[key(r, k)].y)), dt


def solve_gtsam(g, method):
    fg, values, X = gtsam_problem(g)
    n_inliers = len(g["start"]) + len(g["odometry"]) + len(g["ranges"])
    lm = gtsam.LevenbergMarquardtParams()
    t = time.perf_counter()
    if method == "lm":
        est = gtsam.LevenbergMarquardtOptimizer(fg, values, lm).optimize()
    else:
        p = gtsam.GncLMParams(lm)
        p.setLossType({"gm": gtsam.GncLossType.GM, "tls": gtsam.GncLossType.TLS}[method])
        p.setKnownInliers(list(range(n_inliers)))
        opt = gtsam.GncLMOptimizer(fg, values, p)
        opt.setInlierCostThresholdsAtProbability(0.99)
        est = opt.optimize()
    dt = time.perf_counter() - t
    return errors(g, lambda r, k: (est.atPose2(X(r, k)).x(), est.atPose2(X(r, k)).y())), dt


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--fgrcl", default="target/release/fgrcl")
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--bearing-sigma", type=float, default=None,
                    help="the camera's bearing σ (rad); default: the simulation's, √0.1")
    a = ap.parse_args()
    methods = [("fgrcl", "lm"), ("gtsam", "lm"), ("fgrcl", "gm"), ("gtsam", "gm"),
               ("fgrcl", "tls"), ("gtsam", "tls")]
    table = {m: {f: [] for f in FRACTIONS} for m in methods}
    times = {m: 0.0 for m in methods}
    false_share = {f: [] for f in FRACTIONS}
    with tempfile.TemporaryDirectory() as d:
        for f in FRACTIONS:
            for seed in range(1, a.seeds + 1):
                g = graph_of(a.fgrcl, f, seed, a, os.path.join(d, "g.json"))
                false_share[f].append(g["false_detections"] / max(1, len(g["detections"])))
                for lib, m in methods:
                    e, dt = (solve_fgrcl if lib == "fgrcl" else solve_gtsam)(g, m)
                    table[(lib, m)][f].append(e)
                    times[(lib, m)] += dt
    names = {"lm": "LM", "gm": "GNC Geman-McClure", "tls": "GNC TLS"}
    sigma = a.bearing_sigma or math.sqrt(0.1)
    print(f"batch graph, bearing σ {sigma:.3g} rad: position / formation RMSE (m), mean over "
          f"{a.seeds} seeds of {a.steps} keyframes; false share of the detection factors "
          + ", ".join(f"{np.mean(false_share[f]):.2f}" for f in FRACTIONS)
          + "; ratio: formation RMSE at f = 0.8 over f = 0")
    print("| solver | " + " | ".join(f"f = {f:g}" for f in FRACTIONS) + " | 0.8 / 0 | solve time (s) |")
    print("|---" * (len(FRACTIONS) + 3) + "|")
    for lib, m in methods:
        row = [np.mean(table[(lib, m)][f], axis=0) for f in FRACTIONS]
        ratio = row[FRACTIONS.index(0.8)][1] / row[0][1]
        print(f"| {lib} {names[m]} | " + " | ".join(f"{p:.3f} / {q:.3f}" for p, q in row)
              + f" | {ratio:.2f} | {times[(lib, m)]:.1f} |")


if __name__ == "__main__":
    main()
