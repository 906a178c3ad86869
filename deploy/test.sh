#!/usr/bin/env bash
# The test command: installs what is missing, builds, runs every test with CTest, the fuzz
# targets for a bounded time under ASan+UBSan (UWB_FUZZ_SECONDS each, default 20; see
# tests/fuzz/), the soak and chaos program (UWB_SOAK_SECONDS, default 180: kills, restarts and
# a full disk under load; see tests/soak/), the live map in headless Chromium (tests/browser/),
# then the container smoke test (podman: image, compose stack, restart on the volume; see
# README "Docker"). Each stage prints when it starts and how long it took.
set -euo pipefail
cd "$(dirname "$0")/.."
bash deploy/build.sh
printf '\n=== tests (%s)\n' "$(date +%T)"
start=$SECONDS
ctest --test-dir build --output-on-failure -j"$(nproc)"
printf '    took %ds\n' $((SECONDS - start))
printf '\n=== fuzz targets, clang ASan+UBSan (%s)\n' "$(date +%T)"
start=$SECONDS
CXX=clang++ cmake -S . -B build-fuzz -DCMAKE_BUILD_TYPE=RelWithDebInfo -DUWB_FUZZ=ON >/dev/null
cmake --build build-fuzz -j"$(nproc)" --target fuzz_all >/dev/null
printf '    built in %ds\n' $((SECONDS - start))
bash tests/fuzz/run.sh build-fuzz "${UWB_FUZZ_SECONDS:-20}"
printf '    took %ds\n' $((SECONDS - start))
printf '\n=== soak and chaos (%s)\n' "$(date +%T)"
start=$SECONDS
bash tests/soak/run.sh build "${UWB_SOAK_SECONDS:-180}"
printf '    took %ds\n' $((SECONDS - start))
printf '\n=== live map in headless Chromium (%s)\n' "$(date +%T)"
start=$SECONDS
bash tests/browser/run.sh build
printf '    took %ds\n' $((SECONDS - start))
printf '\n=== container smoke test (%s)\n' "$(date +%T)"
start=$SECONDS
bash deploy/smoke-container.sh
printf '    took %ds\n' $((SECONDS - start))
