#!/usr/bin/env bash
# The soak and chaos program (tests/soak/soak_main.cc) for SECONDS (default 180) against the
# uwb-server of BUILD_DIR; extra flags go to the program (--seed N, --server-binary PATH for a
# sanitizer build, ...). Exit status is the program's: 0 only if every check held. The work
# folder (server logs, database) is kept and printed on failure; a tmpfs the program mounted is
# unmounted here even if it crashed.
set -euo pipefail
if [[ $# -lt 1 || ! -d $1 ]]; then
  echo "usage: tests/soak/run.sh BUILD_DIR [SECONDS] [soak flags...]" >&2
  exit 2
fi
build=$1
seconds=${2:-180}
shift $(( $# >= 2 ? 2 : 1 ))
soak=$build/tests/soak/soak
if [[ ! -x $soak ]]; then
  echo "run.sh: $soak missing; build it: cmake --build $build --target soak" >&2
  exit 2
fi
work=$(mktemp -d /tmp/uwb-soak.XXXXXX)
cleanup() {
  if mountpoint -q "$work/db" 2>/dev/null; then umount -l "$work/db" || true; fi
  if [[ -d $work && -z $(ls -A "$work/logs" 2>/dev/null) ]]; then rm -rf "$work"; fi
}
trap cleanup EXIT
start=$(date +%s)
status=0
"$soak" --seconds "$seconds" --work-dir "$work" --server-binary "$build/server/uwb-server" "$@" ||
  status=$?
echo "run.sh: soak exit $status after $(( $(date +%s) - start )) s"
exit "$status"
