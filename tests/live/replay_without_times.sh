#!/bin/bash
# Issue 10 item 4 with the real binaries: a simulated site's tag log with its time_ns column cut
# out, ingested with uwbctl into a fresh uwb-server; prints each tag's stored fixes (the log
# has 31 ranging rounds per tag). usage: tests/live/replay_without_times.sh [BUILD_DIR] [SEED]
set -euo pipefail
B=${1:-build}
SEED=${2:-1}
W=$(mktemp -d)
trap 'kill $PID 2> /dev/null || true; rm -rf "$W"' EXIT
"$B/client/uwb-sim" site --seed "$SEED" --tags 3 --duration 3 --anchor-samples 0 \
  --out "$W/site.csv" --fleet "$W/fleet.csv" > /dev/null
cut -d, -f1-8,10- "$W/site.csv" > "$W/notime.csv"  # column 9 is time_ns
head -1 "$W/notime.csv" | grep -qv time_ns
PORT=$((20000 + RANDOM % 20000))
"$B/server/uwb-server" --insecure-no-auth --listen "127.0.0.1:$PORT" --db "$W/uwb.db" \
  --log-level warn 2> "$W/server.log" &
PID=$!
C=("$B/client/uwbctl" --server "127.0.0.1:$PORT")
for _ in $(seq 50); do "${C[@]}" health > /dev/null 2>&1 && break; sleep 0.1; done
"${C[@]}" devices import "$W/fleet.csv" > /dev/null
"${C[@]}" ingest "$W/notime.csv"
sleep 1  # the last rounds are solved by their deadline
for t in T0 T1 T2; do
  echo "$t: $("${C[@]}" --json positions track $t | grep -c '"tag_id"') fixes of 31 rounds"
done
