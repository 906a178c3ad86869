#!/usr/bin/env bash
# Fails when a C++ source or header is not as clang-format (.clang-format) writes it, naming
# each such file; `clang-format -i FILE` fixes one. Run by the test command.
set -euo pipefail
cd "$(dirname "$0")/.."
if git rev-parse --is-inside-work-tree >/dev/null 2>&1; then
  mapfile -d '' files < <(git ls-files -z '*.cc' '*.h')
else
  mapfile -d '' files < <(find . -path ./build\* -prune -o \( -name '*.cc' -o -name '*.h' \) -print0)
fi
command -v clang-format >/dev/null || { echo "check-format.sh: clang-format is not installed" >&2; exit 1; }
# One clang-format for all: it names each file it would change in a warning line, and fails
# only when it cannot run (a file it cannot read, a .clang-format it cannot parse).
report=$(mktemp)
trap 'rm -f "$report"' EXIT
if ! printf '%s\0' "${files[@]}" | xargs -0 clang-format --dry-run 2>"$report"; then
  echo "check-format.sh: clang-format failed:" >&2
  grep -v 'code should be clang-formatted' "$report" | head -20 >&2 || true
  exit 1
fi
mapfile -t bad < <(sed -n 's/^\([^:]*\):[0-9]*:[0-9]*: warning: code should be clang-formatted.*/\1/p' \
  "$report" | sort -u)
if [ ${#bad[@]} -gt 0 ]; then
  echo "not clang-formatted (${#bad[@]} of ${#files[@]} files; clang-format -i FILE):" >&2
  printf '  %s\n' "${bad[@]}" >&2
  exit 1
fi
echo "    ${#files[@]} files clang-formatted"
