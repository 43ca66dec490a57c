#!/usr/bin/env bash
# Re-runs every command behind the accuracy tables of the README, docs/simulation.md and
# docs/mrclam.md, each into its own folder of OUT, so a change that moves the estimates (a new
# default, another random number generator) can be re-measured in one go. Each `fgrcl ablate`
# prints its table and keeps every seed's value in its summary.json; the GTSAM rows need a
# virtual environment with gtsam==4.3.0 and the fgrcl wheel (docs/python.md), given as VENV
# (leave it empty to skip them). Needs data/MRCLAM_Dataset6 (docs/data.md). About 45 minutes on
# two cores, most of it the MRCLAM Table 1 and the GTSAM solves; the tables are collected in
# OUT/figures.md.
#   cargo build --release -p fgrcl-app
#   FGRCL=target/release/fgrcl VENV=.venv-bench bash bench/doc_figures.sh OUT
# The timing columns of these tables are measured by the same runs; the solver and transport
# timings (docs/solvers.md, docs/team.md, docs/python.md) have their own bench commands.
set -euo pipefail
cd "$(dirname "$0")/.."
B=${FGRCL:-target/release/fgrcl}
V=${VENV:-}
O=${1:?usage: bash bench/doc_figures.sh OUT}
mkdir -p "$O"
M=(--config configs/mrclam.toml)
P='front_end.odometry.kind="between_pose2"'
log() { printf '\n## %s\n' "$*" | tee -a "$O/figures.md"; }
ablate() { "$B" ablate "$@" 2>/dev/null | grep '^|' | tee -a "$O/figures.md"; }

log "README excerpt, docs/simulation.md results and identity (the main command)"
ablate --out "$O/sim-main"

log "docs/simulation.md: sensor ablation"
R='front_end.detection.config.robust={type="cauchy",k=1.0}'
ablate --seeds 20 --out "$O/sim-sensors" \
    --case 'odometry-only:front_end.uwb.enabled=false;front_end.detection.enabled=false' \
    --case 'without-uwb:front_end.uwb.enabled=false' \
    --case 'without-detection:front_end.detection.enabled=false' \
    --case 'oracle:association.method=oracle' --case 'jpda:association.method=jpda' \
    --case "jpda-robust:association.method=jpda;association.p_g=0.9;$R" \
    --case 'jpda-body-frame:front_end.detection.kind=bearing_pose2' \
    --case 'oracle-body-frame:association.method=oracle;front_end.detection.kind=bearing_pose2' \
    --case 'none-ungated-body-frame:association.method=none;association.p_g=1.0;front_end.detection.kind=bearing_pose2' \
    --case 'jpda-per-detection:association.weight_rule=per_detection' \
    --case 'jpda-dead-reckoning:back_end.initialization=dead_reckoning'

log "docs/simulation.md: resilience"
ablate --seeds 20 --out "$O/sim-resilience" \
    --case 'nominal:association.method=jpda' \
    --case 'uwb-off-5s:faults=[{type="sensor_off",sensor="uwb",start=2.0,end=7.0}]' \
    --case 'camera-off-5s:faults=[{type="sensor_off",sensor="camera",start=2.0,end=7.0}]' \
    --case 'robot1-broadcast-lost-5s:communication.outages=[{robot=1,start=2.0,end=7.0}]' \
    --case 'robot2-leaves-5s:faults=[{type="leave",robot=2,start=2.0,end=7.0}]' \
    --case 'loss-30pct:communication.loss_probability=0.3' \
    --case 'delay-2:communication.delay_steps=2' \
    --case 'clutter-burst:faults=[{type="clutter_burst",start=3.0,end=6.0,extra=4}]'

log "docs/simulation.md: outlier breakdown, online"
FGRCL=$B SEEDS=10 bash bench/breakdown.sh "$O/sim-breakdown" | tee -a "$O/figures.md"

log "docs/mrclam.md: Table 1 and the named cases"
ablate "${M[@]}" --table1 --seeds 3 --out "$O/mrclam-table1" \
    --case 'jpda-no-kernel:association.method=jpda;front_end.detection.config={}' \
    --case 'oracle-no-kernel:association.method=oracle;front_end.detection.config={}' \
    --case "jpda-uncalibrated:association.method=jpda;$P" \
    --case "jpda-plain:association.method=jpda;$P;front_end.detection.config={}" \
    --case "oracle-plain:association.method=oracle;$P;front_end.detection.config={}" \
    --case "without-detection-plain:front_end.detection.enabled=false;$P" \
    --case "jpda-lag0.14:association.method=jpda;source.mrclam.odometry_lag=0.14" \
    --case 'jpda-map:association.method=jpda;source.mrclam.landmarks="map"' \
    --case 'oracle-map:association.method=oracle;source.mrclam.landmarks="map"' \
    --case 'jpda-gate99:association.method=jpda;association.p_g=0.99' \
    --case 'jpda-no-tracks:association.method=jpda;association.clutter_tracks.enabled=false'

log "docs/mrclam.md: the gap to the oracle (without the clutter tracks)"
ablate "${M[@]}" --seeds 3 --out "$O/mrclam-gap" --set association.clutter_tracks.enabled=false \
    --case 'oracle:association.method=oracle' --case 'jpda:association.method=jpda' \
    --case 'jpda-ignore:association.method=jpda;source.mrclam.landmarks="ignore"' \
    --case 'jpda-ignore-g99:association.method=jpda;source.mrclam.landmarks="ignore";association.p_g=0.99' \
    --case 'jpda-ignore-nogate:association.method=jpda;source.mrclam.landmarks="ignore";association.p_g=1.0'

log "docs/mrclam.md: each half (three UWB seeds)"
for half in 'first:source.mrclam.duration=378' 'second:source.mrclam.start=378'; do
    h=${half%%:*} s=${half#*:}
    ablate "${M[@]}" --seeds 3 --out "$O/mrclam-$h" \
        --case "proposed-jpda:association.method=jpda;$s" \
        --case "no-tracks:association.method=jpda;association.clutter_tracks.enabled=false;$s" \
        --case "gate99:association.method=jpda;association.p_g=0.99;$s" \
        --case "oracle:association.method=oracle;$s" \
        --case "without-detection:front_end.detection.enabled=false;$s"
done

log "docs/mrclam.md: the marginal prior's Jacobian (99% gate)"
for w in 10 30; do
    for j in exact transported; do
        ablate "${M[@]}" --seeds 1 --out "$O/mrclam-prior-$j-$w" \
            --set association.p_g=0.99 --set back_end.window=$w --set back_end.prior_jacobian=$j \
            --case 'without-detection:front_end.detection.enabled=false' \
            --case 'proposed-jpda:association.method=jpda'
    done
done

log "docs/mrclam.md: Pose2 or Pose3"
ablate "${M[@]}" --seeds 3 --out "$O/mrclam-pose3-range" \
    --case "pose2-range:$P" --case "pose3-gn-range:$P;back_end.state=pose3"
D='front_end.detection.kind="bearing_pose2";association.clutter_tracks.enabled=false'
ablate "${M[@]}" --seeds 1 --out "$O/mrclam-pose3" \
    --case "pose2-bearing:$P;$D" --case "pose3-gn-bearing:$P;$D;back_end.state=pose3" \
    --case "pose3-planar-bearing:$P;$D;back_end.state=pose3;back_end.solver=constrained;back_end.settings={constraints=[{kind=\"planar\"}]}"

log "docs/solvers.md: the incremental smoother in the application"
"$B" ablate --out "$O/sim-incremental" --set back_end.smoother=incremental \
    --set back_end.incremental.max_iterations=5 2>&1 | grep -E '^\||runs in' | tee -a "$O/figures.md"
I='back_end.smoother="incremental"'
ablate "${M[@]}" --seeds 3 --out "$O/mrclam-incremental" \
    --case 'batch:association.method=jpda' \
    --case "incremental:$I;back_end.incremental.max_iterations=5" \
    --case "incremental-fine:$I;back_end.incremental.max_iterations=20;back_end.incremental.relinearize_threshold=0.001;back_end.incremental.relinearize_skip=1"

[ -n "$V" ] || { log "GTSAM rows skipped (VENV unset)"; exit 0; }

log "README and docs/mrclam.md: online, fixed-lag and offline, three UWB seeds"
for s in 1 2 3; do
    "$B" graph "${M[@]}" --set source.mrclam.uwb_seed=$s --out "$O/graph-$s.json" > /dev/null
    "$B" run "${M[@]}" --set source.mrclam.uwb_seed=$s --out "$O/run-$s" > /dev/null 2>&1
    "$V/bin/python" bench/offline_gtsam.py --graph "$O/graph-$s.json" \
        --online "$O/run-$s/runs/run/seed$s" | tee -a "$O/figures.md"
done
log "docs/mrclam.md: without detections, UWB seed 1"
N='front_end.detection.enabled=false'
"$B" graph "${M[@]}" --set "$N" --out "$O/graph-nodet.json" > /dev/null
"$B" run "${M[@]}" --set "$N" --out "$O/run-nodet" > /dev/null 2>&1
"$V/bin/python" bench/offline_gtsam.py --graph "$O/graph-nodet.json" \
    --online "$O/run-nodet/runs/run/seed1" | tee -a "$O/figures.md"

log "docs/simulation.md: outlier breakdown, batch graph, fgrcl and GTSAM"
"$V/bin/python" bench/breakdown_batch.py --fgrcl "$B" | tee -a "$O/figures.md"
"$V/bin/python" bench/breakdown_batch.py --fgrcl "$B" --bearing-sigma 0.01 | tee -a "$O/figures.md"
