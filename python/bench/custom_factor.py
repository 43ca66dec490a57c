"""The cost of a custom Python factor against the native one, and GTSAM's CustomFactor
against its native factor, side by side in one run.

The same 2-D pose chain (N between factors on the `product` chart, a prior) is solved by
Levenberg-Marquardt with: the native `between_pose2`; the same residual and Jacobians in numpy
as one `CustomFactors` batch (one Python call per evaluation of all N factors); the residual
alone (central differences, 1 + 6 calls); and one `CustomFactor` per edge (N calls, GTSAM's
way). The cost is the solver's own linearise + evaluate time per factor and iteration (the same
iterations for every variant). With gtsam importable, GTSAM 4.3's `BetweenFactorPose2` and a
`CustomFactor` doing the same are timed by `linearize` on the same graph.

    python python/bench/custom_factor.py [--n 5000] [--repeats 5] [--json]
"""

import argparse
import json
import math
import statistics
import sys
import time
import pathlib

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "tests"))
import fgrcl  # noqa: E402
from test_custom import between_product  # noqa: E402

SIG = [0.05, 0.05, 0.01]


def problem(n, seed=0):
    rng = np.random.default_rng(seed)
    z = np.column_stack([np.ones(n), np.zeros(n), np.full(n, 0.01)]) + rng.normal(0, 0.02, (n, 3))
    v = fgrcl.Values()
    p = fgrcl.Pose2()
    v.insert(0, p)
    for i in range(n):
        p = p * fgrcl.Pose2(*z[i]).retract(rng.normal(0, 0.05, 3))
        v.insert(i + 1, p)
    return z, v


def graphs(z):
    n = len(z)
    keys = [[i, i + 1] for i in range(n)]
    prior = fgrcl.Factor("prior_pose2", [0], z=fgrcl.Pose2(), config={"noise": fgrcl.diagonal([1e-3] * 3)})
    out = {}
    g = fgrcl.FactorGraph()
    g.add(prior)
    g.add([fgrcl.Factor("between_pose2", k, z=fgrcl.Pose2(*row), config={"chart": "product", "noise": fgrcl.diagonal(SIG)})
           for k, row in zip(keys, z)])
    out["native"] = g
    for name, kw in [("custom, vectorised", {"jacobians": True}),
                     ("custom, vectorised, no Jacobians", {"jacobians": False})]:
        fn = between_product if kw["jacobians"] else (lambda x, d: between_product(x, d)[0])
        g = fgrcl.FactorGraph()
        g.add(prior)
        g.add(fgrcl.CustomFactors(keys, 3, fn, noise=fgrcl.diagonal(SIG), data=z, **kw))
        out[name] = g

    def single(x, d):
        """The same residual and Jacobians for one factor, in plain Python arithmetic."""
        (xi, yi, ti), (xj, yj, tj), (zx, zy, zt) = x[0], x[1], d
        ci, si, cz, sz = math.cos(ti), math.sin(ti), math.cos(zt), math.sin(zt)
        ax, ay, ath = ci * (xj - xi) + si * (yj - yi), -si * (xj - xi) + ci * (yj - yi), tj - ti
        ex, ey = cz * (ax - zx) + sz * (ay - zy), -sz * (ax - zx) + cz * (ay - zy)
        eth = (ath - zt + math.pi) % (2 * math.pi) - math.pi
        ce, se, ca, sa = math.cos(eth), math.sin(eth), math.cos(ath), math.sin(ath)
        ux, uy = -(ca * ax + sa * ay), -(-sa * ax + ca * ay)
        he = np.array([[ce, -se, 0.0], [se, ce, 0.0], [0.0, 0.0, 1.0]])
        ad = np.array([[ca, sa, uy], [-sa, ca, -ux], [0.0, 0.0, 1.0]])
        return np.array([ex, ey, eth]), [-he @ ad, he]

    g = fgrcl.FactorGraph()
    g.add(prior)
    g.add([fgrcl.CustomFactor(k, 3, single, noise=fgrcl.diagonal(SIG), data=row, jacobians=True) for k, row in zip(keys, z)])
    out["custom, one call per factor (GTSAM's way)"] = g
    return out


def per_evaluation(g, v, repeats):
    """Median over repeats of the solver's linearise + evaluate seconds per factor and
    iteration (5 iterations, the same history for every variant: the final costs agree)."""
    costs, rep = [], None
    for _ in range(repeats):
        r = fgrcl.Solver("levenberg-marquardt", max_iterations=5, relative_tolerance=0.0,
                         absolute_tolerance=0.0).optimize(g, v)
        t = r.report["times"]
        costs.append((t["linearize"] + t["evaluate"]) / (len(g) * r.iterations))
        rep = r
    return statistics.median(costs), rep


def gtsam_side(z, v, repeats):
    try:
        import gtsam
    except ImportError:
        return None
    n = len(z)
    noise = gtsam.noiseModel.Diagonal.Sigmas(np.array(SIG))
    values = gtsam.Values()
    for i in range(n + 1):
        p = v[i]
        values.insert(i, gtsam.Pose2(p.x, p.y, p.theta))

    def native():
        g = gtsam.NonlinearFactorGraph()
        for i in range(n):
            g.add(gtsam.BetweenFactorPose2(i, i + 1, gtsam.Pose2(*z[i]), noise))
        return g

    def custom():
        g = gtsam.NonlinearFactorGraph()
        for i in range(n):
            zi = gtsam.Pose2(*z[i])

            def err(this, vals, H, zi=zi):
                k = this.keys()
                a, b = vals.atPose2(k[0]), vals.atPose2(k[1])
                if H is None:
                    return zi.localCoordinates(a.between(b))
                Ha, Hb = np.zeros((3, 3), order="F"), np.zeros((3, 3), order="F")
                e = zi.between(a.between(b, Ha, Hb))
                r = gtsam.Pose2.Logmap(e)
                H[0], H[1] = Ha, Hb
                return r

            g.add(gtsam.CustomFactor(noise, [i, i + 1], err))
        return g

    out = {}
    for name, g in [("native BetweenFactorPose2", native()), ("CustomFactor", custom())]:
        ts = []
        for _ in range(repeats):
            t = time.perf_counter()
            g.linearize(values)
            ts.append(time.perf_counter() - t)
        out[name] = statistics.median(ts) / n
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=5000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    z, v = problem(a.n)
    res = {"n": a.n, "fgrcl": {}, "gtsam": None}
    finals = {}
    for name, g in graphs(z).items():
        cost, rep = per_evaluation(g, v, a.repeats)
        res["fgrcl"][name] = cost
        finals[name] = rep.final_cost
    res["gtsam"] = gtsam_side(z, v, a.repeats)
    if a.json:
        print(json.dumps(res, indent=2))
        return
    base = res["fgrcl"]["native"]
    print(f"solver time on the factors (linearise + evaluate) per factor and iteration, {a.n} between factors, median of {a.repeats}")
    print(f"{'fgrcl':<46} {'µs':>8} {'× native':>9} {'final cost':>14}")
    for name, c in res["fgrcl"].items():
        print(f"  {name:<44} {c * 1e6:8.3f} {c / base:9.1f} {finals[name]:14.6f}")
    if res["gtsam"]:
        gb = res["gtsam"]["native BetweenFactorPose2"]
        print(f"{'GTSAM 4.3 (graph.linearize)':<46} {'µs':>8} {'× native':>9}")
        for name, c in res["gtsam"].items():
            print(f"  {name:<44} {c * 1e6:8.3f} {c / gb:9.1f}")
    else:
        print("(gtsam not importable here: run in a venv with gtsam==4.3.0 for its side)")


if __name__ == "__main__":
    main()
