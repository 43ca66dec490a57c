#!/usr/bin/env bash
# Side by side with factrs 0.3.0 LM (relative and absolute decrease 1e-5, 200 iterations): both
# optimize the same file; factrs's solution is written as g2o and its cost evaluated by fgrcl
# (GTSAM's convention: ½Σ‖whitened residual‖², SE(3) log chart), so costs compare like with like.
set -euo pipefail
cd "$(dirname "$0")/.."
P=${PROBLEMS:-../shared/benchmarks/problems}
cargo build --release -q -p fgrcl-app
cargo build --release -q --manifest-path bench/peers/Cargo.toml
for f in ${@:-sphere2500_odom_init sphere2500_chordal_init w20000_init}; do
  for r in 1 2 3; do
    a=$(bench/peers/target/release/peers "$P/$f.g2o" "/tmp/factrs_$f.g2o" 2>/dev/null | grep library | python3 -c "import json,sys; print(json.load(sys.stdin)['seconds'])")
    c=$(target/release/fgrcl solve --input "/tmp/factrs_$f.g2o" --json --settings '{"max_iterations": 1}' | python3 -c "import json,sys; print(json.load(sys.stdin)['initial_cost'])")
    o=$(target/release/fgrcl solve --input "$P/$f.g2o" --json | python3 -c "import json,sys; d=json.load(sys.stdin); print(d['solve_seconds'], d['final_cost'])")
    echo "$f factrs_s $a factrs_cost $c fgrcl_s_cost $o"
  done
done
