#!/usr/bin/env bash
# The test command: installs what is missing, builds, checks every C++ file is clang-formatted
# (deploy/check-format.sh) and every include goes down the layers (deploy/check-layers.py),
# runs every test with CTest, then the same suite again built by clang under ASan+UBSan
# (build-fuzz, which also holds the fuzz targets), the fuzz targets for a bounded time
# (UWB_FUZZ_SECONDS each, default 20; see tests/fuzz/), the concurrency tests under TSan
# (build-tsan; deploy/sanitize.sh), the soak and chaos program (UWB_SOAK_SECONDS, default 180:
# kills, restarts and a full disk under load; see tests/soak/), the hostile-traffic program
# (UWB_HOSTILE_SECONDS, default 120: every attack at once against honest load; see
# tests/hostile/), the live map in headless
# Chromium (tests/browser/), then the container smoke test (podman: image, compose stack,
# restart on the volume; see README "Docker"). Each stage prints when it starts, how long it
# took and its budget; a stage over its budget says so (the whole run must stay well inside
# CI's 90 minutes on 2 cores).
set -euo pipefail
cd "$(dirname "$0")/.."
jobs=$(nproc)

stage_name=""
stage_start=0
stage_budget=0
begin() {
  stage_name=$1
  stage_budget=$2
  stage_start=$SECONDS
  printf '\n=== %s (%s, budget %ds)\n' "$stage_name" "$(date +%T)" "$stage_budget"
}
end() {
  local took=$((SECONDS - stage_start))
  if [ "$took" -gt "$stage_budget" ]; then
    printf '    took %ds: OVER BUDGET (%ds) for %s\n' "$took" "$stage_budget" "$stage_name"
  else
    printf '    took %ds\n' "$took"
  fi
}

bash deploy/build.sh

begin "format and layers: clang-format on every C++ file, includes down the layers" 60
bash deploy/check-format.sh
python3 deploy/check-layers.py
end

begin "tests" 300
ctest --test-dir build --output-on-failure -j"$jobs"
end

begin "ASan+UBSan build, clang (every test program and the fuzz targets)" 900
bash deploy/sanitize.sh configure address build-fuzz
cmake --build build-fuzz -j"$jobs" --target test_programs >/dev/null
end

begin "tests under ASan+UBSan" 420
bash deploy/sanitize.sh test build-fuzz
end

begin "fuzz targets under ASan+UBSan" 300
bash tests/fuzz/run.sh build-fuzz "${UWB_FUZZ_SECONDS:-20}"
end

begin "TSan build and concurrency tests, clang (with Abseil's mutex instrumented)" 720
bash deploy/sanitize.sh configure thread build-tsan
cmake --build build-tsan -j"$jobs" --target tsan_tests >/dev/null
bash deploy/sanitize.sh test build-tsan
end

begin "soak and chaos" 300
bash tests/soak/run.sh build "${UWB_SOAK_SECONDS:-180}"
end

begin "hostile traffic" 240
"build/tests/hostile/hostile" --seconds "${UWB_HOSTILE_SECONDS:-120}"
end

begin "live map in headless Chromium" 180
bash tests/browser/run.sh build
end

begin "container smoke test" 900
bash deploy/smoke-container.sh
end
