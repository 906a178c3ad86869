#!/usr/bin/env bash
# Container smoke test (a stage of deploy/test.sh): builds the image from a clean clone with
# podman (no Docker engine on CI machines), starts deploy/compose.yaml with a named volume,
# waits for the healthcheck, streams a simulated site from the host into the published port,
# calibrates and activates, reads live positions, backs up while ingest runs, stops the
# container (timed), starts it again on the same volume and checks that samples, jobs and the
# active calibration survived. Everything it keeps is under build/container (the base image's
# rootfs, podman's storage). Skips, saying why, only where podman cannot run at all.
# Needs the host binaries uwbctl and uwb-sim in build/ (deploy/build.sh), or in the build tree
# UWB_HOST_BUILD names (the test command's build-san). UWB_SMOKE_REUSE_IMAGE=1 skips the image
# build when localhost/uwb-server:smoke exists (for working on the later stages only).
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
work=$root/build/container
project=uwbsmoke
port=${UWB_SMOKE_PORT:-50061}
host_build=$root/${UWB_HOST_BUILD:-build}
ctl="$host_build/client/uwbctl --server 127.0.0.1:$port"
sim=$host_build/client/uwb-sim
total_start=$SECONDS

stage() {
  stage_start=$SECONDS
  printf '\n--- container: %s (%s)\n' "$1" "$(date +%T)"
}
took() { printf '    took %ds\n' $((SECONDS - stage_start)); }
fail() {
  echo "FAIL: $*" >&2
  exit 1
}
skip() {
  echo "SKIP container smoke test: $*"
  exit 0
}

stage "podman"
need=()
for p in podman runc debootstrap podman-compose iptables; do
  command -v "$p" >/dev/null || need+=("$p")
done
if [ ${#need[@]} -gt 0 ]; then
  sudo=""
  [ "$(id -u)" -ne 0 ] && sudo="sudo"
  echo "installing ${need[*]}"
  { $sudo apt-get update -qq &&
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends \
      podman runc debootstrap podman-compose iptables uidmap netavark aardvark-dns >/dev/null; } ||
    skip "podman could not be installed with apt-get"
fi
[ "$(id -u)" -eq 0 ] || skip "debootstrap and rootful podman need root (or sudo) here"
mkdir -p "$work"
# runc, not crun: the sandbox refuses crun's setrlimit; storage inside the build dir.
cat >"$work/containers.conf" <<EOF
[containers]
default_ulimits = []
[engine]
runtime = "runc"
EOF
cat >"$work/storage.conf" <<EOF
[storage]
driver = "overlay"
graphroot = "$work/storage"
runroot = "$work/run"
EOF
export CONTAINERS_CONF=$work/containers.conf CONTAINERS_STORAGE_CONF=$work/storage.conf
podman info >/dev/null 2>"$work/podman-info.err" ||
  skip "podman cannot run here: $(tail -1 "$work/podman-info.err")"
podman run --rm --help >/dev/null
took

# No image registry is reachable: the Debian base images come from debootstrap (cached in
# build/container/rootfs). minbase with apt's caches and docs left out is what slim is.
stage "base image (debootstrap bookworm)"
if ! podman image exists docker.io/library/debian:bookworm-slim; then
  if [ ! -d "$work/rootfs" ]; then
    rm -rf "$work/rootfs.tmp"
    debootstrap --variant=minbase bookworm "$work/rootfs.tmp" http://deb.debian.org/debian \
      >"$work/debootstrap.log" 2>&1 || fail "debootstrap: $(tail -3 "$work/debootstrap.log")"
    mv "$work/rootfs.tmp" "$work/rootfs"
  fi
  mkdir -p "$work/rootfs/etc/dpkg/dpkg.cfg.d"
  printf '%s\n' 'path-exclude /usr/share/doc/*' 'path-include /usr/share/doc/*/copyright' \
    'path-exclude /usr/share/man/*' 'path-exclude /usr/share/info/*' \
    'path-exclude /usr/share/locale/*' >"$work/rootfs/etc/dpkg/dpkg.cfg.d/slim"
  tar -C "$work/rootfs" --exclude='./var/cache/apt/archives/*.deb' \
    --exclude='./var/lib/apt/lists/*' --exclude='./var/cache/apt/*.bin' \
    --exclude='./usr/share/doc/*' --exclude='./usr/share/man/*' -c . |
    podman import - docker.io/library/debian:bookworm-slim >/dev/null
  podman tag docker.io/library/debian:bookworm-slim docker.io/library/debian:bookworm
fi
took

stage "image build from a clean clone"
rm -rf "$work/clone"
git clone --quiet --no-hardlinks "$root" "$work/clone"
git -C "$work/clone" checkout --quiet "$(git rev-parse HEAD)"
build_start=$SECONDS
if [ "${UWB_SMOKE_REUSE_IMAGE:-}" = 1 ] && podman image exists localhost/uwb-server:smoke; then
  echo "    reusing localhost/uwb-server:smoke (UWB_SMOKE_REUSE_IMAGE=1)"
else
  podman build --pull=never --format docker -f deploy/Dockerfile -t localhost/uwb-server:smoke \
    "$work/clone" >"$work/build.log" 2>&1 || fail "image build: $(tail -20 "$work/build.log")"
fi
build_s=$((SECONDS - build_start))
size=$(podman image inspect --format '{{.Size}}' localhost/uwb-server:smoke)
size_mb=$((size / 1000000))
echo "    image localhost/uwb-server:smoke: ${size_mb} MB, built in ${build_s}s"
[ "$size_mb" -le 200 ] || fail "image is ${size_mb} MB, over the 200 MB target"
took

stage "compose up (named volume, token file)"
secrets=$work/secrets
rm -rf "$secrets" && mkdir -p "$secrets"
gateway_token=gw-$(openssl rand -hex 16)
operator_token=op-$(openssl rand -hex 16)
printf 'gateway %s site-gw\noperator %s ops\nviewer %s\n' "$gateway_token" "$operator_token" \
  "view-$(openssl rand -hex 16)" >"$secrets/tokens.txt"
chown 10001:10001 "$secrets/tokens.txt"
chmod 600 "$secrets/tokens.txt"
export UWB_IMAGE=localhost/uwb-server:smoke UWB_PORT=$port UWB_TOKENS_FILE=$secrets/tokens.txt
compose() { podman-compose -p "$project" -f "$work/clone/deploy/compose.yaml" "$@"; }
cleanup() {
  compose down -v >/dev/null 2>&1 || true
  jobs -p | xargs -r kill 2>/dev/null || true
}
trap cleanup EXIT
compose down -v >/dev/null 2>&1 || true
compose up -d --no-build uwb-server >"$work/compose.log" 2>&1 ||
  fail "compose up: $(tail -20 "$work/compose.log")"
container=$(podman ps -a --format '{{.Names}}' | grep "^${project}_uwb-server" | head -1)
[ -n "$container" ] || fail "no uwb-server container: $(tail -20 "$work/compose.log")"
wait_healthy() {
  for _ in $(seq 60); do
    podman healthcheck run "$container" >/dev/null 2>&1 && return 0
    sleep 1
  done
  podman logs "$container" | tail -20
  fail "the healthcheck did not pass within 60 s"
}
wait_healthy
echo "    $container healthy; volume $(podman volume ls --format '{{.Name}}' | grep "$project")"
took

stage "a site streamed from the host, calibrated, activated"
out=$work/run-data
rm -rf "$out" && mkdir -p "$out"
export UWB_TOKEN=$operator_token
$sim site --anchors 12 --tags 0 --anchor-samples 60 --seed 3 --fleet "$out/fleet.csv" \
  --truth "$out/truth.json" --out "$out/site.csv" >/dev/null
$ctl devices import "$out/fleet.csv" >/dev/null
UWB_TOKEN=$gateway_token $sim gateway --server "127.0.0.1:$port" --anchors 12 --tags 0 \
  --anchor-samples 60 --seed 3 --rate 0 --gateway site-gw >"$out/gateway.log" 2>&1
job=$($ctl calibrate --method best --reference surveyed --wait --json |
  tail -1 | sed -n 's/^{"job_id":"\([0-9]*\)".*/\1/p')
[ -n "$job" ] || fail "calibration job did not succeed"
$ctl calibration activate "$job" >/dev/null
echo "    $(grep -m1 '^streamed' "$out/gateway.log"); job $job (best) active"
took

stage "live positions"
$sim site --anchors 12 --tags 2 --anchor-samples 0 --duration 5 --seed 3 --out "$out/tags.csv" \
  >/dev/null
UWB_TOKEN=$gateway_token $ctl ingest "$out/tags.csv" --gateway site-gw >/dev/null
sleep 0.5
$ctl positions | tee "$out/positions.txt" | head -4
grep -q '^T0' "$out/positions.txt" || fail "no live position for T0"
took

stage "backup while ingest runs"
# About 20 000 samples at 5000/s: the gateway streams for ~4 s around the backup.
$sim gateway --server "127.0.0.1:$port" --anchors 12 --tags 0 \
  --anchor-samples 300 --seed 4 --rate 5000 --gateway backup-gw >"$out/ingest2.log" 2>&1 &
ingest=$!
sleep 1
kill -0 $ingest 2>/dev/null || fail "the ingest ended before the backup started"
$ctl backup "$out/during.db" >"$out/backup.log"
kill -0 $ingest 2>/dev/null && running="ingest still running" || running="ingest done"
echo "    backup finished ($running): $(tail -1 "$out/backup.log")"
wait $ingest || fail "ingest during the backup failed: $(tail -3 "$out/ingest2.log")"
echo "    $(grep -m1 '^streamed' "$out/ingest2.log")"
[ "$(sqlite3 "$out/during.db" 'PRAGMA integrity_check')" = ok ] || fail "backup integrity"
echo "    backup: integrity ok, $(sqlite3 "$out/during.db" 'SELECT count(*) FROM samples') samples"
took

count() { sqlite3 "$1" "SELECT (SELECT count(*) FROM samples) || ' samples, ' ||
  (SELECT count(*) FROM calibration_jobs) || ' jobs, active ' ||
  (SELECT coalesce(max(job_id), 'none') FROM active_calibration)"; }
$ctl backup "$out/before.db" >/dev/null
before=$(count "$out/before.db")

stage "stop (SIGTERM, timed) and start on the same volume"
# A position watcher stays open across the stop: the server must end it, not wait for it.
$ctl positions watch >"$out/watch.log" 2>&1 &
watcher=$!
sleep 0.5
# podman complains on stderr that no systemd runs its healthcheck timers: harmless here.
stop_start=$(date +%s%N)
podman stop -t 10 "$container" >/dev/null 2>>"$work/podman.log"
stop_ms=$((($(date +%s%N) - stop_start) / 1000000))
code=$(podman inspect --format '{{.State.ExitCode}}' "$container")
echo "    podman stop took ${stop_ms} ms, exit code $code; the server's own log:"
podman logs "$container" 2>&1 | grep -E 'event=server\.(signal|draining|stopped)' | tail -3 |
  cut -c1-110 | sed 's/^/      /'
[ "$code" = 0 ] || fail "uwb-server exited $code on SIGTERM: $(podman logs "$container" | tail)"
podman logs "$container" 2>&1 | grep -q 'event=server.stopped' || fail "no server.stopped line"
[ "$stop_ms" -lt 10000 ] || fail "stop took ${stop_ms} ms: killed at Docker's 10 s grace"
for _ in $(seq 50); do kill -0 $watcher 2>/dev/null || break; sleep 0.1; done
kill -0 $watcher 2>/dev/null && fail "the position watcher was not ended by the stop"
echo "    the open position watcher ended: $(tail -1 "$out/watch.log" | cut -c1-80)"
podman start "$container" >/dev/null 2>>"$work/podman.log"
wait_healthy
$ctl backup "$out/after.db" >/dev/null
after=$(count "$out/after.db")
echo "    before: $before"
echo "    after:  $after"
[ "$before" = "$after" ] || fail "the restart lost data"
$ctl calibration config | head -2 >/dev/null || fail "no active calibration after restart"
took

printf '\ncontainer smoke test passed in %ds: image %s MB built in %ss, stop %s ms\n' \
  $((SECONDS - total_start)) "$size_mb" "$build_s" "$stop_ms"
