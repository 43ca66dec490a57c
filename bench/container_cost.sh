#!/usr/bin/env bash
# Instructions (callgrind) of a Gauss-Newton iteration on sphere2500 and of window steps on the
# N10 team problem, with the shipped typed factors and with the hand-written ones they replaced,
# side by side; the difference between R2 and R1 repeats cancels the loading.
#   bash bench/container_cost.sh   (needs valgrind and data/problems, see docs/data.md)
set -euo pipefail
cd "$(dirname "$0")/.."
cargo bench -p fg-solvers --bench container_cost --no-run 2> /tmp/container_cost.build
bin=$(grep -o 'target/release/deps/container_cost-[0-9a-f]*' /tmp/container_cost.build | tail -1)
count() {
    valgrind --tool=callgrind --callgrind-out-file=/dev/null "$bin" "$@" 2>&1 |
        sed -n 's/.*Collected : \([0-9]*\).*/\1/p'
}
printf '%-28s %16s %16s %8s\n' "what" "typed" "hand-written" "ratio"
for spec in "gn sphere2500_odom_init 1 4" "gn multirobot_N10_K200 1 4" "window multirobot_N10_K200 40 120"; do
    set -- $spec
    t=$(( $(count typed "$1" "$2" "$4") - $(count typed "$1" "$2" "$3") ))
    h=$(( $(count handwritten "$1" "$2" "$4") - $(count handwritten "$1" "$2" "$3") ))
    n=$(( $4 - $3 ))
    printf '%-28s %16d %16d %8.4f\n' "$1 $2 (per repeat)" $((t / n)) $((h / n)) \
        "$(echo "$t / $h" | bc -l)"
done
