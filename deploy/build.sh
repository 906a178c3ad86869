#!/usr/bin/env bash
# Installs what is missing, then configures and builds the project (Release) into ./build.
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
timed cmake -S . -B build -DCMAKE_BUILD_TYPE=Release >/dev/null
stage "build"
timed cmake --build build -j"$(nproc)"
