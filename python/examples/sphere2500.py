"""Solve a pose graph, plot it with matplotlib, run a 2-seed ablation and print its table.

    python examples/sphere2500.py path/to/sphere2500.g2o [--out sphere2500.png]

sphere2500 is the standard 3-D benchmark (2500 poses on a sphere, 4949 edges); any g2o or
TORO file works.
"""

import argparse

import matplotlib

matplotlib.use("Agg")  # files, no window
import matplotlib.pyplot as plt  # noqa: E402

import fgrcl  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("graph", help="a g2o or TORO pose-graph file, e.g. sphere2500.g2o")
    ap.add_argument("--out", default="sphere2500.png")
    ap.add_argument("--seeds", type=int, default=2)
    a = ap.parse_args()

    graph, initial, summary = fgrcl.read_g2o(a.graph)
    if summary["priors"] == 0:
        graph.add_gauge_prior(initial)
    result = fgrcl.optimize(graph, initial, "levenberg-marquardt")
    print(f"{a.graph}: {len(initial)} poses, {len(graph)} factors")
    print(f"cost {result.initial_cost:.3f} -> {result.final_cost:.3f} in {result.iterations} "
          f"iterations ({result.termination}, {result.report['solve_seconds']:.3f} s)")

    fig = plt.figure(figsize=(10, 5))
    for i, (title, values) in enumerate([("initial", initial), ("optimised", result.values)]):
        p = values.positions()
        ax = fig.add_subplot(1, 2, i + 1, projection="3d" if p.shape[1] == 3 else None)
        ax.plot(*p.T, lw=0.5)
        ax.set_title(title)
    fig.tight_layout()
    fig.savefig(a.out, dpi=120)
    print(f"plot: {a.out}")

    config = fgrcl.Config.default(["source.simulation.steps=100"])
    ablation = fgrcl.ablate(config, cases={"none": ["association.method=none"],
                                           "jpda": ["association.method=jpda"]}, seeds=a.seeds)
    print(ablation["table"])


if __name__ == "__main__":
    main()
