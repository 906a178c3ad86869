#!/usr/bin/env bash
# The test command: installs what is missing, builds, and runs every test with CTest.
set -euo pipefail
cd "$(dirname "$0")/.."
bash deploy/build.sh
printf '\n=== tests (%s)\n' "$(date +%T)"
start=$SECONDS
ctest --test-dir build --output-on-failure -j"$(nproc)"
printf '    took %ds\n' $((SECONDS - start))
