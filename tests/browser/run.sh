#!/usr/bin/env bash
# The live map page in a real browser: starts the real uwb-server (temporary database, free
# ports, bearer tokens) with a floor plan, calibrates a simulated site, adds a zone one simulated
# tag walks into, and drives the page in Debian's headless Chromium with playwright-core
# (map_test.mjs), which starts uwb-sim's live gateway streaming the tags once the page is open. Screenshots go to
# BUILD_DIR/artifacts/browser/. Fails naming the check that did not hold.
#   bash tests/browser/run.sh BUILD_DIR
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
build=$(cd "${1:?usage: tests/browser/run.sh BUILD_DIR}" && pwd)
server=$build/server/uwb-server
ctl_bin=$build/client/uwbctl
sim=$build/client/uwb-sim
for b in "$server" "$ctl_bin" "$sim"; do
  [ -x "$b" ] || { echo "browser test: $b is missing; build uwb-server, uwbctl and uwb-sim" >&2; exit 1; }
done
chromium=${UWB_CHROMIUM:-/usr/bin/chromium}
[ -x "$chromium" ] || { echo "browser test: no $chromium; run deploy/install-deps.sh (apt-get install chromium)" >&2; exit 1; }
command -v npm >/dev/null || { echo "browser test: npm is missing; run deploy/install-deps.sh" >&2; exit 1; }
if [ ! -d "$here/node_modules/playwright-core" ]; then
  (cd "$here" && npm ci --no-audit --no-fund --loglevel=error) || {
    echo "browser test: npm ci in tests/browser failed (is the npm registry reachable?)" >&2; exit 1; }
fi

artifacts=$build/artifacts/browser
mkdir -p "$artifacts"
work=$(mktemp -d)
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill -TERM "$p" 2>/dev/null || true; done
  for p in "${pids[@]}"; do wait "$p" 2>/dev/null || true; done
  cp "$work"/*.log "$artifacts/" 2>/dev/null || true
  rm -rf "$work"
}
trap cleanup EXIT

token() { head -c 18 /dev/urandom | od -An -tx1 | tr -d ' \n'; }
viewer=$(token) operator=$(token) gateway=$(token)
printf 'viewer %s map-test\noperator %s ops\ngateway %s site-gw\n' "$viewer" "$operator" "$gateway" \
  >"$work/tokens.txt"
chmod 600 "$work/tokens.txt"

# A floor plan of the simulated 20 x 15 m room: 440 x 340 px at 5 cm, its top-left corner at
# site (-1, 16), so the walls (1 m inside the image's edges) fall on the room's.
cat >"$work/plan.svg" <<'SVG'
<svg xmlns="http://www.w3.org/2000/svg" width="440" height="340" viewBox="0 0 440 340">
  <rect width="440" height="340" fill="#fbfaf6"/>
  <rect x="20" y="20" width="400" height="300" fill="none" stroke="#8a8578" stroke-width="6"/>
  <path d="M220 20V140M220 200V320M20 170H120M170 170H220" stroke="#8a8578" stroke-width="3" fill="none"/>
  <rect x="300" y="240" width="100" height="60" fill="#ece8dc"/>
</svg>
SVG

seed=7
site=(--anchors 8 --seed "$seed")
walk=("${site[@]}" --tags 3 --anchor-samples 0 --duration 40)
"$sim" site "${site[@]}" --tags 0 --anchor-samples 30 --out "$work/cal.csv" --fleet "$work/fleet.csv" \
  >/dev/null
"$sim" site "${walk[@]}" --out "$work/walk.csv" --truth "$work/walk-truth.json" >/dev/null
zone=$(node "$here/pick_zone.mjs" "$work/walk-truth.json")

"$server" --listen 127.0.0.1:0 --http-listen 127.0.0.1:0 --db "$work/uwb.db" \
  --auth-tokens "$work/tokens.txt" --zone-min-dwell-ms 300 --tracking-filter \
  --http-floor-plan "$work/plan.svg" --http-floor-plan-origin -1,16 --http-floor-plan-scale 0.05 \
  2>"$work/server.log" &
pids+=($!)
grpc_port="" http_port=""
for _ in $(seq 100); do
  grpc_port=$(sed -n 's/.*event=server.started .*port=\([0-9]*\).*/\1/p' "$work/server.log")
  http_port=$(sed -n 's/.*event=http.started .*port=\([0-9]*\).*/\1/p' "$work/server.log")
  [ -n "$grpc_port" ] && [ -n "$http_port" ] && break
  kill -0 "${pids[0]}" 2>/dev/null || break
  sleep 0.1
done
if [ -z "$grpc_port" ] || [ -z "$http_port" ]; then
  echo "browser test: uwb-server did not start; its log:" >&2
  cat "$work/server.log" >&2
  exit 1
fi
# A setup call that could not connect (a loaded machine's gRPC handshake timing out) is tried
# again, up to 3 times; a call the server answered is not. Its output (and errors) on stdout.
ctl() {
  local out attempt
  for attempt in 1 2 3; do
    if out=$("$ctl_bin" --server "127.0.0.1:$grpc_port" --token "$operator" "$@" 2>&1); then
      printf '%s\n' "$out"
      return 0
    fi
    case $out in
      *"failed to connect"*) echo "browser test: uwbctl $1 could not connect (attempt $attempt)" >&2
                             sleep 0.5 ;;
      *) break ;;
    esac
  done
  printf 'browser test: uwbctl %s failed: %s\n' "$*" "$out" >&2
  return 1
}

# The site: surveyed anchors, a calibration from their pairs (active), and two zones.
ctl devices import "$work/fleet.csv" >/dev/null
ctl ingest "$work/cal.csv" --gateway site-gw >/dev/null
job=$(ctl calibrate --method paper --reference surveyed --json | sed -n 's/^{"job_id":"\([0-9]*\)".*/\1/p')
[ -n "$job" ] || { echo "browser test: the calibration job was not started" >&2; exit 1; }
# Polled rather than watched (--wait): a short call is all a loaded CI machine has to get through.
for _ in $(seq 100); do
  "$ctl_bin" --server "127.0.0.1:$grpc_port" --token "$operator" calibration show "$job" --json \
    2>/dev/null | grep -q '"status":"succeeded"' && break
  sleep 0.2
done
ctl calibration activate "$job" >/dev/null || {
  echo "browser test: calibration job $job did not succeed within 20 s:" >&2
  exit 1
}
ctl zones add walk-in --polygon "$zone" >/dev/null
ctl zones add dock --polygon '15,1;19,1;19,4;15,4' >/dev/null

# The tags walk in real time (their 240 samples/s), 40 s at most: the browser test starts this
# once the page is open, so the zone is entered while it watches, and stops it when done.
{
  printf 'exec'
  printf ' %q' "$sim" gateway "${walk[@]}" --server "127.0.0.1:$grpc_port" --token "$gateway" \
    --gateway site-gw --rate 240 --batch-size 12
  printf ' 2>%q\n' "$work/sim.log"
} >"$work/stream.sh"

UWB_MAP_URL="http://127.0.0.1:$http_port" UWB_VIEWER_TOKEN="$viewer" UWB_CHROMIUM="$chromium" \
  UWB_ARTIFACTS="$artifacts" UWB_ANCHORS=8 UWB_TAGS=3 UWB_ZONE=walk-in UWB_GATEWAY=site-gw \
  UWB_STREAM="$work/stream.sh" UWB_SERVER_PID="${pids[0]}" node "$here/map_test.mjs"
