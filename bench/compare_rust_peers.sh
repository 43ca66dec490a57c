#!/usr/bin/env bash
# Side by side with the Rust peers: factrs 0.3.0 LM (relative and absolute decrease 1e-5, 200
# iterations) and apex-solver 1.5.0 LM (cost and parameter tolerance 1e-5, 200 iterations, its
# 2-D pose-graph preset on SE(2) files; edges and priors weighted by the files' information
# matrices). Each peer's solution is written as g2o and its cost evaluated by fgrcl (GTSAM's
# convention: ½Σ‖whitened residual‖², SE(3) log chart), so costs compare like with like; times
# are each library's optimize call. Medians of 3 alternating runs are what the README reports.
#   bench/compare_rust_peers.sh [problem ...]
# FACTRS_TARGET / APEX_TARGET reuse existing build directories (the peers build for minutes).
set -euo pipefail
cd "$(dirname "$0")/.."
P=${FG_PROBLEMS:-data/problems}
FT=${FACTRS_TARGET:-bench/peers/target}
AT=${APEX_TARGET:-bench/peers-apex/target}
cargo build --release -q -p fgrcl-app
cargo build --release -q --manifest-path bench/peers/Cargo.toml --target-dir "$FT"
cargo build --release -q --manifest-path bench/peers-apex/Cargo.toml --target-dir "$AT"
cost() {
  target/release/fgrcl solve --input "$1" --json --settings '{"max_iterations": 1}' |
    python3 -c "import json,sys; print(json.load(sys.stdin)['initial_cost'])"
}
for f in ${@:-sphere2500_odom_init sphere2500_chordal_init w20000_init}; do
  for r in 1 2 3; do
    a=$("$FT/release/peers" "$P/$f.g2o" "/tmp/factrs_$f.g2o" 2>/dev/null | grep library | python3 -c "import json,sys; print(json.load(sys.stdin)['seconds'])")
    b=$("$AT/release/peers-apex" "$P/$f.g2o" "/tmp/apex_$f.g2o" 2>/dev/null | python3 -c "import json,sys; d=json.load(sys.stdin); print(d['seconds'], d['iterations'])")
    o=$(target/release/fgrcl solve --input "$P/$f.g2o" --json | python3 -c "import json,sys; d=json.load(sys.stdin); print(d['solve_seconds'], d['final_cost'], d['iterations'])")
    echo "$f factrs_s $a factrs_cost $(cost "/tmp/factrs_$f.g2o") apex_s_iterations $b apex_cost $(cost "/tmp/apex_$f.g2o") fgrcl_s_cost_iterations $o"
  done
done
