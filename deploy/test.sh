#!/usr/bin/env bash
# The test command: installs what is missing, builds, runs every test with CTest, then the
# container smoke test (podman: image, compose stack, restart on the volume; see README "Docker").
set -euo pipefail
cd "$(dirname "$0")/.."
bash deploy/build.sh
printf '\n=== tests (%s)\n' "$(date +%T)"
start=$SECONDS
ctest --test-dir build --output-on-failure -j"$(nproc)"
printf '    took %ds\n' $((SECONDS - start))
printf '\n=== container smoke test (%s)\n' "$(date +%T)"
start=$SECONDS
bash deploy/smoke-container.sh
printf '    took %ds\n' $((SECONDS - start))
