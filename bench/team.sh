#!/usr/bin/env bash
# The team of processes side by side with the in-process run, in one go:
#   bash bench/team.sh [CONFIG] [SPEED] [KILL_AT] [RESTART_AT]
# (defaults: configs/mrclam.toml, 20, 10, 15; the kill and restart times are seconds after the
# team starts). Needs `cargo build --release -p fgrcl-app --features zenoh` first. Prints Zenoh's
# loopback latency, bytes per robot, step times, the lockstep team against the in-process run,
# the realtime team's late keyframes, a node killed (SIGKILL) and restarted, and the nodes
# reading their sensors live from `fgrcl replay` (lockstep and realtime).
set -euo pipefail
cd "$(dirname "$0")/.."
cfg=${1:-configs/mrclam.toml}
speed=${2:-20}
kill_at=${3:-10}
restart_at=${4:-15}
F=target/release/fgrcl
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
$F bench-transport --messages 2000 --bytes 400 --json > "$out/latency.json"
t=$(date +%s%N); $F run --config "$cfg" --robot-threads 2 --out "$out/inproc" > /dev/null
inproc=$(( ($(date +%s%N) - t) / 1000000 ))
t=$(date +%s%N); $F team --config "$cfg" --out "$out/lockstep" --base-port 17600 > /dev/null
lockstep=$(( ($(date +%s%N) - t) / 1000000 ))
$F team --config "$cfg" --clock realtime --speed "$speed" --out "$out/realtime" \
    --base-port 17610 > /dev/null
$F team --config "$cfg" --clock realtime --speed "$speed" --out "$out/restart" \
    --base-port 17620 --kill "2@$kill_at" --restart "2@$restart_at" > /dev/null
t=$(date +%s%N); $F team --config "$cfg" --sensors transport --out "$out/live" \
    --base-port 17630 > /dev/null
live=$(( ($(date +%s%N) - t) / 1000000 ))
$F team --config "$cfg" --sensors transport --clock realtime --speed "$speed" \
    --out "$out/live_realtime" --base-port 17640 > /dev/null
split='communication.partitions=[{groups=[[0,1],[2,3,4]],start=300.0,end=310.0}]'
$F team --config "$cfg" --set "$split" --out "$out/split" --base-port 17650 > /dev/null
python3 - "$out" "$inproc" "$lockstep" "$speed" "$live" <<'PY'
import json, math, sys
d, speed = sys.argv[1], sys.argv[4]
inproc, lockstep = float(sys.argv[2]) / 1e3, float(sys.argv[3]) / 1e3
lat = json.load(open(f"{d}/latency.json"))
print(f"zenoh loopback latency ({lat['bytes']} B): median {lat['median_us']:.0f} us, p99 {lat['p99_us']:.0f} us")
ip, ls = json.load(open(f"{d}/inproc/summary.json")), json.load(open(f"{d}/lockstep/summary.json"))
n = len(ip["rows"])
nodes = lambda run: [json.load(open(f"{d}/{run}/nodes/robot{r}.json")) for r in range(n)]
lsn, rtn, rsn = nodes("lockstep"), nodes("realtime"), nodes("restart")
span = lsn[0]["times"][-1] - lsn[0]["times"][0]
same = all(open(f"{d}/inproc/runs/run/seed1/robot{r}_estimate.tum").read()
           == open(f"{d}/lockstep/runs/run/seed1/robot{r}_estimate.tum").read() for r in range(n))
print(f"{span:.0f} s of data: in-process {inproc:.1f} s ({span/inproc:.0f}x real time), "
      f"{n} node processes in lockstep {lockstep:.1f} s ({span/lockstep:.0f}x); "
      f"lockstep estimates {'identical to' if same else 'DIFFERENT from'} the in-process run")
print("| robot | bytes/message mean / max | kB/s | step ms in-process median / p99 (CPU median) | node, lockstep (CPU median) | realtime x" + speed + ": late keyframes / late messages |")
print("|---|---|---|---|---|---|")
for r in range(n):
    a, b, m = ip["rows"][r], ls["rows"][r], ip["rows"][r]["messages"]
    rt = rtn[r]
    print(f"| {r} | {m['mean_bytes']:.0f} / {m['max_bytes']} | {m['bytes_per_second']/1e3:.2f} | "
          f"{a['step_ms_median']:.2f} / {a['step_ms_p99']:.2f} ({a['step_cpu_ms_median']:.2f}) | "
          f"{b['step_ms_median']:.2f} / {b['step_ms_p99']:.2f} ({b['step_cpu_ms_median']:.2f}) | "
          f"{rt['keyframes_late']} of {len(rt['times'])} / {rt['track']['messages']['late']} |")
truth = [[float(x) for x in l.split()[1:3]] for l in open(f"{d}/inproc/runs/run/seed1/robot2_truth.tum")]
back = rsn[2]["track"]
k0 = back["first_keyframe"]
def rms(est, ref):
    s = [(a["t"][0] - b[0]) ** 2 + (a["t"][1] - b[1]) ** 2 for a, b in zip(est, ref)]
    return math.sqrt(sum(s) / max(len(s), 1))
after = rms(back["estimate"], truth[k0:])
plain = rms(rtn[2]["track"]["estimate"][k0:], truth[k0:])
print(f"robot 2 SIGKILLed and restarted: rejoined at keyframe {k0} "
      f"({back['counts'].get('estimator.relocalized', 0)} relocalisation); position RMSE from there "
      f"{after:.3f} m, the uninterrupted realtime run's {plain:.3f} m on the same keyframes")
for r in range(n):
    if r == 2:
        continue
    c = rsn[r]["track"]["counts"]
    print(f"  robot {r}: uwb.rejected.unavailable {c.get('uwb.rejected.unavailable', 0)}, "
          f"received.rejoin {c.get('received.rejoin', 0)}, peer timeouts {rsn[r]['peer_timeouts']}")
fin = all(all(math.isfinite(v) for p in o["track"]["estimate"] for v in p["t"]) for o in rsn)
print(f"every estimate finite: {fin}")
live = float(sys.argv[5]) / 1e3
same = all(open(f"{d}/inproc/runs/run/seed1/robot{r}_estimate.tum").read()
           == open(f"{d}/live/runs/run/seed1/robot{r}_estimate.tum").read() for r in range(n))
rp = json.load(open(f"{d}/live/nodes/replay.json"))
lrt = nodes("live_realtime")
print(f"live sensors from fgrcl replay, lockstep: {live:.1f} s ({span/live:.0f}x real time), estimates "
      f"{'identical to' if same else 'DIFFERENT from'} the in-process run; sensor traffic per robot "
      f"{min(rp['bytes'])/span/1e3:.2f}-{max(rp['bytes'])/span/1e3:.2f} kB/s "
      f"({min(rp['messages'])}-{max(rp['messages'])} messages)")
print(f"live sensors, realtime x{speed}: late keyframes " + " / ".join(str(o['keyframes_late']) for o in lrt)
      + f" of {len(lrt[0]['times'])}; wait from a keyframe's data to its update, median / p99 ms: "
      + ", ".join(f"{o['wait_ms_median']:.1f} / {o['wait_ms_p99']:.1f}" for o in lrt))
spl = nodes("split")
times = lsn[0]["times"]
def err(est, r, a, b):
    tr = [[float(x) for x in l.split()[1:3]] for l in open(f"{d}/inproc/runs/run/seed1/robot{r}_truth.tum")]
    ks = [k for k, t in enumerate(times) if a <= t < b]
    s = [(est[k]["t"][0] - tr[k][0]) ** 2 + (est[k]["t"][1] - tr[k][1]) ** 2 for k in ks]
    return math.sqrt(sum(s) / max(len(s), 1))
print("team split {0,1} | {2,3,4} for 10 s at 300 s (lockstep), position RMSE (m) split / uninterrupted:")
for r in range(n):
    c = spl[r]["track"]["counts"]
    a, b = spl[r]["track"]["estimate"], lsn[r]["track"]["estimate"]
    print(f"  robot {r}: during {err(a, r, 300, 310):.3f} / {err(b, r, 300, 310):.3f}, "
          f"the 30 s after {err(a, r, 310, 340):.3f} / {err(b, r, 310, 340):.3f}; "
          f"message.dropped.partition {c.get('message.dropped.partition', 0)}, peer timeouts {spl[r]['peer_timeouts']}")
fin = all(all(math.isfinite(v) for p in o["track"]["estimate"] for v in p["t"]) for o in spl)
print(f"  every estimate finite: {fin}")
PY
