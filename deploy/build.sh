#!/usr/bin/env bash
# Installs what is missing, then configures and builds the project (Release) into ./build, one
# translation unit per folder of sources (unity: 386 s instead of 660-780 s cold on 2 cores). A
# developer's own build may leave it off: the sources build either way.
set -euo pipefail
cd "$(dirname "$0")/.."

stage() { printf '\n=== %s (%s)\n' "$1" "$(date +%T)"; }
timed() {
  local start=$SECONDS
  "$@"
  printf '    took %ds\n' $((SECONDS - start))
}

stage "dependencies"
timed bash deploy/install-deps.sh
stage "configure"
timed cmake -S . -B build -DCMAKE_BUILD_TYPE=Release -DCMAKE_UNITY_BUILD=ON >/dev/null
stage "build"
timed cmake --build build -j"$(nproc)"
