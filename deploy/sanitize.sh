#!/usr/bin/env bash
# Sanitizer builds of the test suite, as the test command (deploy/test.sh) runs them.
#   deploy/sanitize.sh configure address|thread DIR   configure DIR with clang
#   deploy/sanitize.sh test DIR                       run DIR's tests under its sanitizer
# address: every test program under ASan+UBSan, with the fuzz targets (UWB_FUZZ=ON); build the
# target test_programs (not the benchmarks) and the whole suite runs. thread: every target under
# TSan; build the target tsan_tests and those run: every test whose threads meet — the store's
# writer thread and reader pool, the tracker with its queue, fix history writer and watchers, the
# zone monitor with its listeners, calibration jobs on their workers and the PSO's threads, and
# all that meets through gRPC, HTTP and MQTT: ingest streams, position and job watches,
# reconnecting gateway clients, the real uwb-server stopped and restarted, the push feed, the
# MQTT publisher against a real broker. The Debian libraries (gRPC, Abseil, SQLite) are not
# instrumented, so a report is in our code or at its boundary, with one exception made good:
# gRPC hands a call's state between threads under absl::Mutex, which TSan cannot see in
# Debian's build, so configure builds Abseil's synchronization library under TSan from Debian's
# own source (deploy/tsan-abseil.sh) and the tests load it in place of Debian's. Any report
# fails the test that produced it (halt_on_error; ASan also reports leaks).
set -euo pipefail
cd "$(dirname "$0")/.."

# Tests that time a deadline or a rate are given more room by the tests themselves; these are
# what the runtime needs: a report fails the process, with a stack.
# A 16 MiB quarantine (default 256): with the default, an ASan server's RSS grows ~12 MiB/s for
# its first 20 s and the soak's flat-RSS check fails on the quarantine, not on a leak.
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=0:detect_stack_use_after_return=0:quarantine_size_mb=16}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
export TSAN_OPTIONS=${TSAN_OPTIONS:-halt_on_error=1:second_deadlock_stack=1:ignore_noninstrumented_modules=1:suppressions=$PWD/deploy/tsan.supp}

case "${1:-}" in
  configure)
    mode=${2:?address or thread}
    dir=${3:?build folder}
    case "$mode" in
      address) flags=(-DUWB_FUZZ=ON) ;;
      thread)
        flags=(-DUWB_SANITIZE=thread)
        bash deploy/tsan-abseil.sh "$dir"
        ;;
      *) echo "sanitize.sh: mode '$mode' is not accepted; use address or thread" >&2; exit 2 ;;
    esac
    # One translation unit per folder of sources (unity): a third of the compile time.
    CC=clang CXX=clang++ cmake -S . -B "$dir" -DCMAKE_BUILD_TYPE=Release -DCMAKE_UNITY_BUILD=ON \
      "${flags[@]}" >/dev/null
    ;;
  test)
    dir=${2:?build folder}
    if grep -q 'UWB_SANITIZE:STRING=thread' "$dir/CMakeCache.txt"; then
      # The tests of tsan_tests (tests/CMakeLists.txt), with the instrumented absl::Mutex; the
      # processes they start inherit it.
      tests='^(storage|live|zone_monitor|jobs|calibration|rpc|zone_rpc|grpc_negative|http|mqtt_broker)_tests\.'
      [ -f "$dir/tsan-lib/libabsl_synchronization.so.20220623" ] || {
        echo "sanitize.sh: $dir/tsan-lib has no instrumented Abseil; run configure thread first" >&2
        exit 1
      }
      LD_LIBRARY_PATH="$(realpath "$dir")/tsan-lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}" \
        ctest --test-dir "$dir" --output-on-failure -j"$(nproc)" -R "$tests" --timeout 300
    else
      ctest --test-dir "$dir" --output-on-failure -j"$(nproc)" --timeout 300
    fi
    ;;
  *)
    echo "usage: deploy/sanitize.sh configure address|thread DIR | test DIR" >&2
    exit 2
    ;;
esac
