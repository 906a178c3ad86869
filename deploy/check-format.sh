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
# One clang-format for all: it names each file it would change in a warning line.
mapfile -t bad < <(printf '%s\0' "${files[@]}" | xargs -0 clang-format --dry-run 2>&1 |
  sed -n 's/^\([^:]*\):[0-9]*:[0-9]*: \(warning\|error\): code should be clang-formatted.*/\1/p' |
  sort -u)
if [ ${#bad[@]} -gt 0 ]; then
  echo "not clang-formatted (${#bad[@]} of ${#files[@]} files; clang-format -i FILE):" >&2
  printf '  %s\n' "${bad[@]}" >&2
  exit 1
fi
echo "    ${#files[@]} files clang-formatted"
