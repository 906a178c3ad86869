#!/usr/bin/env bash
# The main job: builds what is missing, simulates the paper's calibration jig (4 DW1000
# devices, every pair at 2 m, 900 exchanges per pair, +-20 ppm crystals, asymmetric replies)
# and prints the per-pair mean range error with no calibration (the paper's Table 1 "No"
# column, ~154 m) next to what the true antenna delays would give.
set -euo pipefail
cd "$(dirname "$0")/.."
bash deploy/build.sh >/dev/null
out=${UWB_DEMO_DIR:-build/demo}
mkdir -p "$out"
seed=${SEED:-1}

echo "== simulating the paper's jig (seed $seed) -> $out/jig.csv, $out/jig-truth.json"
build/client/uwb-sim jig --devices 4 --distance 2 --samples 900 --seed "$seed" \
  --out "$out/jig.csv" --truth "$out/jig-truth.json"
echo
echo "== per-pair mean range error (Table 1): no calibration vs the true delays"
build/client/uwb-sim evaluate --log "$out/jig.csv" --truth "$out/jig-truth.json"
