#!/usr/bin/env bash
# The outlier breakdown curve on the simulation (#16): false detections at a share f of all
# detections (source.simulation.false_fraction; f = 0 is the run without any false detection),
# position and formation RMSE of the online estimators with the oracle, no association, JPDA
# and JPDA with a 90% gate and a Cauchy kernel, over SEEDS seeds.
#   FGRCL=target/release/fgrcl SEEDS=10 bash bench/breakdown.sh [OUT]
set -euo pipefail
fgrcl="${FGRCL:-target/release/fgrcl}"
seeds="${SEEDS:-10}"
out="${1:-$(mktemp -d)/breakdown}"
robust='association.p_g=0.9;front_end.detection.config.robust={type="cauchy",k=1.0}'
cases=()
for f in 0 0.2 0.4 0.6 0.8 0.9; do
    if [ "$f" = 0 ]; then
        src="source.simulation.detections_min=0;source.simulation.detections_max=0"
    else
        src="source.simulation.false_fraction=$f"
    fi
    for m in oracle none jpda; do
        cases+=(--case "$m@$f:association.method=$m;$src")
    done
    cases+=(--case "jpda-robust@$f:association.method=jpda;$robust;$src")
done
"$fgrcl" ablate "${cases[@]}" --seeds "$seeds" --out "$out" > /dev/null
python3 - "$out" <<'PY'
import collections, json, sys
s = json.load(open(sys.argv[1] + "/summary.json"))
tab = collections.defaultdict(lambda: collections.defaultdict(list))
for r in s["rows"]:
    m, f = r["case"].split("@")
    tab[m][f].append((r["position_rmse"]["mean"], r["formation_rmse"]["mean"]))
fs = ["0", "0.2", "0.4", "0.6", "0.8", "0.9"]
print(f"position / formation RMSE (m), mean over the robots and {len(s['seeds'])} seeds; "
      "last column: position RMSE at f = 0.8 over f = 0")
print("| method | " + " | ".join(f"f = {f}" for f in fs) + " | 0.8 / 0 |")
print("|---" * (len(fs) + 2) + "|")
for m in ["oracle", "none", "jpda", "jpda-robust"]:
    cells = []
    for f in fs:
        v = tab[m][f]
        cells.append(f"{sum(x[0] for x in v) / len(v):.3f} / {sum(x[1] for x in v) / len(v):.3f}")
    pos = lambda f: sum(x[0] for x in tab[m][f]) / len(tab[m][f])
    print(f"| {m} | " + " | ".join(cells) + f" | {pos('0.8') / pos('0'):.2f} |")
PY
