#!/usr/bin/env bash
# The main job: builds what is missing, starts uwb-server on its embedded SQLite database, and
# plays a simulated fleet through it end to end:
#   1. the paper's calibration jig (4 DW1000 devices, every pair at 2 m, 900 exchanges per pair,
#      +-20 ppm crystals, asymmetric replies) ingested with uwbctl (twice: stored once), then
#      calibrated with all five methods -> the paper's Table 1, one column per method;
#   2. an installed site (20 anchors at surveyed positions, 10 % NLOS, 30-300 exchanges per
#      pair) streamed live by a simulated gateway, calibrated in situ against the survey with
#      `paper` and `best`, the best result activated and its register values printed;
#   3. three tags walking through the site for 20 s: their exchanges are ingested, the server
#      solves live positions with the active calibration, and the fixes are compared with the
#      simulator's tag paths.
set -euo pipefail
cd "$(dirname "$0")/.."
bash deploy/build.sh >/dev/null
out=${UWB_DEMO_DIR:-build/demo}
seed=${SEED:-1}
port=${UWB_DEMO_PORT:-50051}
rm -rf "$out" && mkdir -p "$out"
sim=build/client/uwb-sim
ctl="build/client/uwbctl --server 127.0.0.1:$port"

echo "== uwb-server on 127.0.0.1:$port, database $out/uwb.db (log: $out/server.log)"
build/server/uwb-server --listen "127.0.0.1:$port" --db "$out/uwb.db" --insecure-no-auth \
  >"$out/server.log" 2>&1 &
server=$!
trap 'kill -TERM $server 2>/dev/null; wait $server 2>/dev/null || true' EXIT
for _ in $(seq 50); do $ctl health >/dev/null 2>&1 && break; sleep 0.1; done
$ctl health

echo
echo "== 1. the paper's jig (seed $seed): simulate, ingest twice"
$sim jig --devices 4 --distance 2 --samples 900 --seed "$seed" \
  --out "$out/jig.csv" --truth "$out/jig-truth.json" --gateway jig
$ctl ingest "$out/jig.csv"
$ctl ingest "$out/jig.csv"
jobs=()
for method in none rough official paper best; do
  id=$($ctl calibrate --method "$method" --reference jig:2 --wait --json | \
       tail -1 | sed -n 's/^{"job_id":"\([0-9]*\)".*/\1/p')
  jobs+=("$id")
done
echo
echo "== Table 1: mean range error per pair (m) by calibration method"
$ctl calibration compare "${jobs[@]}" --csv "$out/table1"

echo
echo "== 2. a surveyed site: 20 anchors, 10 % NLOS, unequal sample counts, live gateway"
$sim site --anchors 20 --tags 0 --anchor-samples 30 --anchor-samples-max 300 \
  --nlos-fraction 0.1 --seed "$seed" --fleet "$out/site-fleet.csv" --truth "$out/site-truth.json" \
  --out "$out/site.csv"
$ctl devices import "$out/site-fleet.csv"
since=$(date +%s%N)  # the jig used A0..A2 too: calibrate the site on its own samples only
$sim gateway --server "127.0.0.1:$port" --anchors 20 --tags 0 --anchor-samples 30 \
  --anchor-samples-max 300 --nlos-fraction 0.1 --seed "$seed" --rate 20000 --gateway site-gw
for method in paper best; do
  $ctl calibrate --method "$method" --reference surveyed --from "$since" --wait --json \
    >"$out/site-$method.json"
done
echo
echo "== site: delays solved in situ vs the simulator's truth (ticks of 15.65 ps)"
$sim check-delays --truth "$out/site-truth.json" "$out/site-paper.json" "$out/site-best.json"
best=$(tail -1 "$out/site-best.json" | sed -n 's/^{"job_id":"\([0-9]*\)".*/\1/p')
$ctl calibration activate "$best"
$ctl calibration config | head -8
echo "..."

echo
echo "== 3. three tags walking the site for 20 s: live positions with calibration $best"
$sim site --anchors 20 --tags 3 --anchor-samples 0 --duration 20 --nlos-fraction 0.1 \
  --seed "$seed" --out "$out/tags.csv" --truth "$out/tags-truth.json"
$ctl ingest "$out/tags.csv"
sleep 0.5  # the tracker solves each tag's last epoch after 200 ms without input
# A whole log arrives at once, faster than the fix checks solve it: wait (bounded) until the
# stored fixes stop growing.
previous=-1
for _ in $(seq 60); do
  fixes=$($ctl positions track T2 --json | grep -o '"quality"' | wc -l || true)
  [ "$fixes" = "$previous" ] && break
  previous=$fixes
  sleep 0.5
done
$ctl positions
for tag in T0 T1 T2; do $ctl positions track "$tag" --json >"$out/track-$tag.json"; done
echo
echo "== live fixes vs the simulator's tag paths (3D error)"
$sim check-positions --truth "$out/tags-truth.json" "$out"/track-T*.json
echo
echo "done: tables and CSV in $out/"
