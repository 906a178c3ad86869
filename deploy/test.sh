#!/usr/bin/env bash
# The test command: installs what is missing, builds, runs every test with CTest, the fuzz
# targets for a bounded time under ASan+UBSan (UWB_FUZZ_SECONDS each, default 30; see
# tests/fuzz/), then the container smoke test (podman: image, compose stack, restart on the
# volume; see README "Docker").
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
bash tests/fuzz/run.sh build-fuzz "${UWB_FUZZ_SECONDS:-30}"
printf '    took %ds\n' $((SECONDS - start))
printf '\n=== container smoke test (%s)\n' "$(date +%T)"
start=$SECONDS
bash deploy/smoke-container.sh
printf '    took %ds\n' $((SECONDS - start))
