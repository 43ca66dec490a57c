#!/usr/bin/env bash
# One digest of every estimate a binary gives on the main command (2 seeds), the resilience
# cases (and camera off, keyframe_every = 3) and the MRCLAM fixture: run it with the binary
# before and after a change that should not move any estimate, and compare the two lines.
#   bash bench/estimate_digest.sh [FGRCL] [OUT_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
B=${1:-target/release/fgrcl}
O=${2:-$(mktemp -d)}
"$B" --seeds 2 --out "$O/main" > /dev/null 2>&1
"$B" ablate --seeds 2 --out "$O/res" \
    --case 'uwb-off-5s:faults=[{type="sensor_off",sensor="uwb",start=2.0,end=7.0}]' \
    --case 'robot1-broadcast-lost-5s:communication.outages=[{robot=1,start=2.0,end=7.0}]' \
    --case 'robot2-leaves-5s:faults=[{type="leave",robot=2,start=2.0,end=7.0}]' \
    --case 'loss-30pct:communication.loss_probability=0.3' --case 'delay-2:communication.delay_steps=2' \
    --case 'clutter-burst:faults=[{type="clutter_burst",start=3.0,end=6.0,extra=4}]' \
    --case 'camera-off:faults=[{type="sensor_off",sensor="camera",start=2.0,end=7.0}]' \
    --case 'keyframes-3:front_end.keyframe_every=3' > /dev/null 2>&1
"$B" run --config configs/mrclam.toml \
    --set source.mrclam.path=fgrcl-app/tests/fixtures/mrclam6_60s --out "$O/mrclam" > /dev/null 2>&1
cd "$O"
n=$(find . -name '*_estimate.tum' | wc -l)
echo "$(find . -name '*_estimate.tum' | sort | xargs md5sum | md5sum | cut -d' ' -f1) over $n estimate files in $O"
