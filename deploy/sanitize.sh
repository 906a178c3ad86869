#!/usr/bin/env bash
# Sanitizer builds of the test suite, as the test command (deploy/test.sh) runs them.
#   deploy/sanitize.sh configure address|thread DIR   configure DIR with clang
#   deploy/sanitize.sh test DIR                       run DIR's tests under its sanitizer
# address: every target under ASan+UBSan, with the fuzz targets (UWB_FUZZ=ON); the whole
# suite runs. thread: every target under TSan; build the target tsan_tests and only those
# concurrency tests run: the store's writer thread and reader pool, the tracker with its queue,
# fix history writer and watchers, the zone monitor with its listeners, calibration jobs on their
# workers while ingest commits (tsan_tests below). The
# Debian libraries (gRPC, Abseil, SQLite) are not instrumented: a report is in our code or at
# its boundary. Any report fails the test that produced it (halt_on_error; ASan also reports leaks).
set -euo pipefail
cd "$(dirname "$0")/.."

# Tests that time a deadline or a rate are given more room by the tests themselves; these are
# what the runtime needs: a report fails the process, with a stack.
# A 16 MiB quarantine (default 256): with the default, an ASan server's RSS grows ~12 MiB/s for
# its first 20 s and the soak's flat-RSS check fails on the quarantine, not on a leak.
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=0:detect_stack_use_after_return=0:quarantine_size_mb=16}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
export TSAN_OPTIONS=${TSAN_OPTIONS:-halt_on_error=1:second_deadlock_stack=1:ignore_noninstrumented_modules=1:suppressions=$PWD/deploy/tsan.supp}
# Not the tests whose threads meet through gRPC's callback API (ingest streams, watch RPCs, the
# gateway client): Debian's gRPC is not instrumented, so the ordering its core gives a
# reactor's callbacks is invisible to TSan, and every such test reports races in gRPC's own
# hand-over (measured: 45 of 184 tests, all inside grpc:: or std::function code gRPC's headers
# instantiate). Those run under ASan+UBSan with the whole suite.
tsan_tests='^(storage_tests|zone_monitor_tests|jobs_tests)\.|^live_tests\.(PositionTrackerTest|TagClockTest|TagEpochsTest|FixWriterTest)\.'

case "${1:-}" in
  configure)
    mode=${2:?address or thread}
    dir=${3:?build folder}
    case "$mode" in
      address) flags=(-DUWB_FUZZ=ON) ;;
      thread) flags=(-DUWB_SANITIZE=thread) ;;
      *) echo "sanitize.sh: mode '$mode' is not accepted; use address or thread" >&2; exit 2 ;;
    esac
    # One translation unit per folder of sources (unity): a third of the compile time.
    CC=clang CXX=clang++ cmake -S . -B "$dir" -DCMAKE_BUILD_TYPE=Release -DCMAKE_UNITY_BUILD=ON \
      "${flags[@]}" >/dev/null
    ;;
  test)
    dir=${2:?build folder}
    if grep -q 'UWB_SANITIZE:STRING=thread' "$dir/CMakeCache.txt"; then
      ctest --test-dir "$dir" --output-on-failure -j"$(nproc)" -R "$tsan_tests" \
        --timeout 300
    else
      ctest --test-dir "$dir" --output-on-failure -j"$(nproc)" --timeout 300
    fi
    ;;
  *)
    echo "usage: deploy/sanitize.sh configure address|thread DIR | test DIR" >&2
    exit 2
    ;;
esac
