#!/usr/bin/env python3
"""Scale benchmark: `fgrcl solve` against GTSAM 4.3 on generated pose graphs, same files.

Usage (from the repository root, after `cargo build --release -p fgrcl-app`):
    python3 -m venv .venv-gtsam && .venv-gtsam/bin/pip install gtsam==4.3.0
    .venv-gtsam/bin/python bench/scale.py [--kinds chain2d,chain3d,star2d] [--sizes 10000,100000]
        [--star-edges 100000] [--repeats 1] [--timeout 1800] [--dir /tmp/fg-scale] [--write]

Cases: chain2d and chain3d at --sizes poses (default 10^4, 10^5, 10^6; odometry plus local loop
closures, see bench/gen_posegraph.py), star2d (and star3d if asked) with --star-edges edges
(hub + leaves, default 10^5). Files are generated into --dir when missing and reused otherwise.
Each run is a fresh process under `/usr/bin/time -v` (peak RSS = "Maximum resident set size"),
fgrcl and GTSAM alternately:
  fgrcl: `fgrcl solve --input FILE --json` (levenberg-marquardt, its defaults); the time is the
         report's solve_seconds (parsing excluded, load_seconds reported apart).
  GTSAM: this script with --gtsam-child FILE: gtsam.readG2o, then (the files have no priors)
         the same gauge prior fgrcl adds on the smallest key (Pose3: sigma 1e-3 rad rotation,
         1e-2 m translation, rotation first; Pose2: 1e-3 m, 1e-3 m, 1e-4 rad), then
         LevenbergMarquardtOptimizer with default parameters; the time is optimize() alone.
Peak RSS of GTSAM includes the Python interpreter with numpy and gtsam imported (the baseline,
printed first). Prints a markdown table; --write also writes bench/results-scale.json.
"""
import argparse
import json
import os
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
FGRCL = os.path.join(ROOT, "target", "release", "fgrcl")
VENV_PY = os.path.join(ROOT, ".venv-gtsam", "bin", "python")


def gtsam_child(path):
    t0 = time.perf_counter()
    import gtsam
    if path == "-":  # the baseline: interpreter with gtsam imported
        print(json.dumps({"import_seconds": time.perf_counter() - t0}))
        return
    is3d = any(l.startswith("VERTEX_SE3") for l in open(path))
    t1 = time.perf_counter()
    graph, initial = gtsam.readG2o(path, is3d)
    k = min(initial.keys())
    if is3d:  # fgrcl's add_gauge_prior; Pose3 tangent: rotation first
        noise = gtsam.noiseModel.Diagonal.Sigmas([1e-3, 1e-3, 1e-3, 1e-2, 1e-2, 1e-2])
        graph.add(gtsam.PriorFactorPose3(k, initial.atPose3(k), noise))
    else:
        noise = gtsam.noiseModel.Diagonal.Sigmas([1e-3, 1e-3, 1e-4])
        graph.add(gtsam.PriorFactorPose2(k, initial.atPose2(k), noise))
    load = time.perf_counter() - t1
    opt = gtsam.LevenbergMarquardtOptimizer(graph, initial, gtsam.LevenbergMarquardtParams())
    t2 = time.perf_counter()
    result = opt.optimize()
    dt = time.perf_counter() - t2
    print(json.dumps(dict(solve_seconds=dt, load_seconds=load, iterations=opt.iterations(),
                          initial_cost=graph.error(initial), final_cost=graph.error(result),
                          factors=graph.size())))


def timed(cmd, timeout):
    """Runs cmd under /usr/bin/time -v; returns (stdout, wall s, peak MB) or an error string."""
    with tempfile.NamedTemporaryFile("r", suffix=".time") as tf:
        t0 = time.perf_counter()
        p = subprocess.Popen(["/usr/bin/time", "-v", "-o", tf.name] + cmd, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True, start_new_session=True)
        try:
            out, err = p.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)  # the session of time and its child only
            p.communicate()
            return "timeout"
        wall = time.perf_counter() - t0
        if p.returncode != 0:
            return f"failed ({p.returncode}): {err.strip()[-300:]}"
        m = re.search(r"Maximum resident set size \(kbytes\): (\d+)", tf.read())
        return out, wall, int(m.group(1)) / 1024 if m else float("nan")


def run_fgrcl(path, timeout):
    r = timed([FGRCL, "solve", "--input", path, "--json"], timeout)
    if isinstance(r, str):
        return dict(error=r)
    d = json.loads(r[0])
    return dict(solve_seconds=d["solve_seconds"], load_seconds=d["load_seconds"], wall_seconds=r[1],
                peak_mb=r[2], iterations=d["iterations"], initial_cost=d["initial_cost"],
                final_cost=d["final_cost"], termination=d.get("termination"),
                linear_solves=sum(h["linear_solves"] for h in d["history"]),
                warnings=d.get("warnings", []))


def run_gtsam(py, path, timeout):
    r = timed([py, os.path.abspath(__file__), "--gtsam-child", path], timeout)
    if isinstance(r, str):
        return dict(error=r)
    d = json.loads(r[0].strip().splitlines()[-1])
    d.update(wall_seconds=r[1], peak_mb=r[2])
    return d


def ensure(py, kind, poses, seed, folder):
    path = os.path.join(folder, f"{kind}_{poses}_s{seed}.g2o")
    if not os.path.exists(path):
        os.makedirs(folder, exist_ok=True)
        tmp = path + ".part"
        subprocess.run([py, os.path.join(HERE, "gen_posegraph.py"), "--kind", kind, "--poses",
                        str(poses), "--seed", str(seed), "--out", tmp], check=True)
        os.replace(tmp, path)
    edges = sum(1 for l in open(path) if l.startswith("EDGE"))
    return path, edges


def summarise(runs):
    ok = [r for r in runs if "error" not in r]
    if not ok:
        return runs[0]
    s = dict(ok[0])
    s["solve_seconds"] = statistics.median(r["solve_seconds"] for r in ok)
    s["peak_mb"] = max(r["peak_mb"] for r in ok)
    s["runs"] = runs
    return s


def fmt(r, key, f):
    if "error" in r:
        return "timeout" if r["error"] == "timeout" else "failed"
    return f % r[key]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--gtsam-child", help=argparse.SUPPRESS)
    ap.add_argument("--kinds", default="chain2d,chain3d,star2d")
    ap.add_argument("--sizes", default="10000,100000,1000000", help="chain poses")
    ap.add_argument("--star-edges", default="100000", help="star edges (poses = edges + 1)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--timeout", type=float, default=1800, help="seconds per run")
    ap.add_argument("--dir", default="/tmp/fg-scale")
    ap.add_argument("--python", default=VENV_PY if os.path.exists(VENV_PY) else sys.executable,
                    help="interpreter with numpy and gtsam (generator and GTSAM runs)")
    ap.add_argument("--write", action="store_true", help="write bench/results-scale.json")
    a = ap.parse_args()
    if a.gtsam_child:
        return gtsam_child(a.gtsam_child)
    cases = []
    for kind in a.kinds.split(","):
        sizes = a.star_edges if kind.startswith("star") else a.sizes
        cases += [(kind, int(float(n)) + kind.startswith("star")) for n in sizes.split(",")]
    files = [ensure(a.python, kind, poses, a.seed, a.dir) for kind, poses in cases]
    base = timed([a.python, os.path.abspath(__file__), "--gtsam-child", "-"], 120)
    base_mb = base[2] if not isinstance(base, str) else float("nan")
    print(f"\nGTSAM baseline (python + import gtsam): {base_mb:.0f} MB peak RSS\n")
    print("| kind | poses | edges | fgrcl solve s | fgrcl peak MB | GTSAM optimize s | GTSAM peak MB "
          "| GTSAM/fgrcl | µs/edge fgrcl / GTSAM | µs/edge/iteration fgrcl / GTSAM "
          "| iterations fgrcl / GTSAM | fgrcl linear solves, µs/edge/solve "
          "| final cost fgrcl | final cost GTSAM |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    rows = []
    for (kind, poses), (path, edges) in zip(cases, files):
        fr, gr = [], []
        for rep in range(a.repeats):  # alternately, first one then the other
            order = [0, 1] if rep % 2 == 0 else [1, 0]
            for w in order:
                if w == 0:
                    fr.append(run_fgrcl(path, a.timeout))
                else:
                    gr.append(run_gtsam(a.python, path, a.timeout))
        f, g = summarise(fr), summarise(gr)
        ratio = (f"{g['solve_seconds'] / f['solve_seconds']:.2f}x"
                 if "error" not in f and "error" not in g else "")
        per = lambda r, it: fmt(r, "", "") if "error" in r else "%.2f" % (
            r["solve_seconds"] / edges * 1e6 / (r["iterations"] if it else 1))
        us = lambda it: f"{per(f, it)} / {per(g, it)}"
        its = f"{fmt(f, 'iterations', '%d')} / {fmt(g, 'iterations', '%d')}"
        solves = "" if "error" in f else "%d, %.2f" % (
            f["linear_solves"], f["solve_seconds"] / edges * 1e6 / max(f["linear_solves"], 1))
        print(f"| {kind} | {poses} | {edges} | {fmt(f, 'solve_seconds', '%.3f')} | {fmt(f, 'peak_mb', '%.0f')} "
              f"| {fmt(g, 'solve_seconds', '%.3f')} | {fmt(g, 'peak_mb', '%.0f')} | {ratio} | {us(0)} | {us(1)} "
              f"| {its} | {solves} | {fmt(f, 'final_cost', '%.9g')} | {fmt(g, 'final_cost', '%.9g')} |",
              flush=True)
        rows.append(dict(kind=kind, poses=poses, edges=edges, file=path, seed=a.seed, fgrcl=f, gtsam=g))
    print("\nLoad (parse) s, fgrcl / GTSAM: " + ", ".join(
        f"{r['kind']} {r['poses']}: {fmt(r['fgrcl'], 'load_seconds', '%.2f')} / {fmt(r['gtsam'], 'load_seconds', '%.2f')}"
        for r in rows))
    if a.write:
        out = os.path.join(HERE, "results-scale.json")
        json.dump(dict(gtsam_baseline_mb=base_mb, rows=rows), open(out, "w"), indent=1)
        print(f"wrote {out}")


if __name__ == "__main__":
    main()
