"""What the binding adds to a solve: the same pose graph solved by `fgrcl solve` and from
Python, alternating, side by side in one run.

The command line reports its solve time (load excluded); from Python the wall time of
`Solver.optimize` is taken (copying the values in, the report and values out, the GIL
released and taken back), and the report's own solve time beside it.

    python python/bench/overhead.py --input sphere2500.g2o --fgrcl target/release/fgrcl [--repeats 5]
"""

import argparse
import json
import statistics
import subprocess
import time

import fgrcl


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--input", required=True, help="a g2o or TORO pose graph")
    ap.add_argument("--fgrcl", required=True, help="the fgrcl binary")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    g, v, summary = fgrcl.read_g2o(a.input)
    if summary["priors"] == 0:
        g.add_gauge_prior(v)
    cli, wall, inner, costs = [], [], [], set()
    for _ in range(a.repeats):
        out = subprocess.run([a.fgrcl, "solve", "--input", a.input, "--json"], check=True,
                             capture_output=True, text=True).stdout
        c = json.loads(out)
        cli.append(c["solve_seconds"])
        costs.add(round(c["final_cost"], 6))
        s = fgrcl.Solver()  # a fresh solver each time, as each command-line run has
        t = time.perf_counter()
        r = s.optimize(g, v)
        wall.append(time.perf_counter() - t)
        inner.append(r.report["solve_seconds"])
        costs.add(round(r.final_cost, 6))
    res = {
        "input": a.input, "variables": len(v), "factors": len(g), "repeats": a.repeats,
        "cli_solve_seconds": statistics.median(cli),
        "python_wall_seconds": statistics.median(wall),
        "python_report_solve_seconds": statistics.median(inner),
        "same_final_cost": len(costs) == 1,
    }
    res["python_over_cli"] = res["python_wall_seconds"] / res["cli_solve_seconds"]
    if a.json:
        print(json.dumps(res, indent=2))
        return
    print(f"{a.input}: {len(v)} variables, {len(g)} factors; median of {a.repeats}, alternating")
    print(f"  fgrcl solve (reported solve time)        {res['cli_solve_seconds'] * 1e3:9.1f} ms")
    print(f"  Python Solver.optimize (wall)            {res['python_wall_seconds'] * 1e3:9.1f} ms")
    print(f"  Python (the report's own solve time)     {res['python_report_solve_seconds'] * 1e3:9.1f} ms")
    print(f"  Python wall / command line               {res['python_over_cli']:9.3f}")
    print(f"  same final cost: {res['same_final_cost']}")


if __name__ == "__main__":
    main()
