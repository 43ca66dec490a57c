#!/usr/bin/env bash
# The team's nodes on separate hosts of one machine: one network namespace per robot, joined by
# a bridge (10.99.0.0/24, addresses of these namespaces only), each `fgrcl node` listening on its
# own address and connecting to the others'. Checks that the lockstep estimates equal the
# in-process run's. Needs root, iproute2 and `cargo build --release -p fgrcl-app --features zenoh`
# (or FGRCL=path/to/fgrcl built with the feature).
#   bash bench/team_netns.sh [--set PATH=VALUE]...
# Exits 0 on equality, 1 on a difference, 77 when network namespaces are not available here.
set -euo pipefail
cd "$(dirname "$0")/.."
F=${FGRCL:-$PWD/target/release/fgrcl}
sets=("$@")
[ ${#sets[@]} -eq 0 ] && sets=(--set source.simulation.steps=100)
robots=$("$F" run "${sets[@]}" --json --out "$(mktemp -d)" | python3 -c 'import json,sys; print(len(json.load(sys.stdin)))')
tag="fgrcl$$"
if ! ip netns add "${tag}x" 2>/dev/null; then
    echo "network namespaces are not available here" >&2
    exit 77
fi
ip netns del "${tag}x"
out=$(mktemp -d)
cleanup() {
    for r in $(seq 0 $((robots - 1))); do ip netns del "$tag$r" 2>/dev/null || true; done
    ip link del "${tag}br" 2>/dev/null || true
    rm -rf "$out"
}
trap cleanup EXIT
ip link add "${tag}br" type bridge
ip link set "${tag}br" up
for r in $(seq 0 $((robots - 1))); do
    ip netns add "$tag$r"
    ip link add "${tag}v$r" type veth peer name eth0 netns "$tag$r"
    ip link set "${tag}v$r" master "${tag}br" up
    ip -n "$tag$r" addr add "10.99.0.$((r + 1))/24" dev eth0
    ip -n "$tag$r" link set eth0 up
    ip -n "$tag$r" link set lo up
done
"$F" run "${sets[@]}" --robot-threads 1 --out "$out/inproc" > /dev/null
pids=()
for r in $(seq 0 $((robots - 1))); do
    connect=()
    for j in $(seq 0 $((robots - 1))); do
        [ "$j" -ne "$r" ] && connect+=(--connect "tcp/10.99.0.$((j + 1)):7447")
    done
    ip netns exec "$tag$r" "$F" node "${sets[@]}" --robot "$r" \
        --listen "tcp/10.99.0.$((r + 1)):7447" "${connect[@]}" --peer-timeout 20 \
        --out "$out/nodes" 2> "$out/robot$r.log" &
    pids+=($!)
done
for p in "${pids[@]}"; do wait "$p"; done
python3 - "$out" "$robots" <<'PY'
import json, sys
d, n = sys.argv[1], int(sys.argv[2])
worst = 0.0
for r in range(n):
    a = [l.split()[1:] for l in open(f"{d}/inproc/runs/run/seed1/robot{r}_estimate.tum")]
    b = [l.split()[1:] for l in open(f"{d}/nodes/robot{r}_estimate.tum")]
    assert len(a) == len(b), (r, len(a), len(b))
    worst = max([worst] + [abs(float(x) - float(y)) for p, q in zip(a, b) for x, y in zip(p, q)])
    o = json.load(open(f"{d}/nodes/robot{r}.json"))
    assert o["peer_timeouts"] == 0, o["peer_timeouts"]
print(f"{n} nodes in {n} network namespaces (10.99.0.1-{n}): largest difference to the in-process run {worst:.1e}")
sys.exit(0 if worst == 0.0 else 1)
PY
