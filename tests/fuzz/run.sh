#!/usr/bin/env bash
# Runs every fuzz target for a bounded time from its seed corpus (copied: the tree is not
# written), under the ASan+UBSan build of UWB_FUZZ=ON. Fails on the first crash or broken
# invariant, leaving the input in $out/<target>/ for a regression test.
# Usage: tests/fuzz/run.sh BUILD_DIR [SECONDS_PER_TARGET]   (default 30)
set -euo pipefail
build=$(cd "$1" && pwd)
seconds=${2:-30}
here=$(cd "$(dirname "$0")" && pwd)
out=$(mktemp -d /tmp/uwb-fuzz.XXXXXX)
status=0
for target in "$build"/tests/fuzz/*_fuzz; do
  name=$(basename "$target" _fuzz)
  mkdir -p "$out/$name/corpus"
  cp "$here/corpus/$name/"* "$out/$name/corpus/"
  dict=()
  [ -f "$here/$name.dict" ] && dict=(-dict="$here/$name.dict")
  log="$out/$name/log"
  if (cd "$out/$name" && "$target" -max_total_time="$seconds" -print_final_stats=1 \
        -rss_limit_mb=2048 "${dict[@]}" corpus >"$log" 2>&1); then
    runs=$(sed -n 's/^Done \([0-9]*\) runs.*/\1/p' "$log")
    cov=$(grep -o 'cov: [0-9]*' "$log" | tail -1)
    printf '    %-14s %10s inputs in %ss, %s, corpus %s files\n' "$name" "$runs" "$seconds" \
      "$cov" "$(ls "$out/$name/corpus" | wc -l)"
  else
    echo "    $name: FAILED (input and log in $out/$name)"
    # head closing the pipe early is no failure of its own (with pipefail it ended the loop, 141)
    { grep -E "invariant broken|ERROR|SUMMARY|runtime error" "$log" | head -5 | sed 's/^/      /'; } || true
    status=1
  fi
done
[ $status -eq 0 ] && rm -rf "$out"
exit $status
