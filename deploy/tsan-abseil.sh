#!/usr/bin/env bash
# Builds Abseil's synchronization library (absl::Mutex) under ThreadSanitizer from Debian's own
# source of the installed version, into DIR/tsan-lib, for the TSan stage (deploy/sanitize.sh)
# to load in place of Debian's build.
#   deploy/tsan-abseil.sh DIR
# Why: gRPC hands a call's state from thread to thread under grpc_core::Mutex, an absl::Mutex.
# Debian's Abseil is not instrumented, so TSan sees none of those hand-overs and reports every
# test whose threads meet through gRPC (45 of 184 did); Abseil built with -fsanitize=thread
# annotates each lock and unlock for TSan, which then sees the order gRPC gives. The same
# source and version, so the library is a drop-in for the one gRPC was linked against.
set -euo pipefail
dir=$(realpath -m "${1:?build folder}")
out="$dir/tsan-lib"
lib=libabsl_synchronization.so.20220623
read -r package version < <(dpkg-query -W -f='${source:Package} ${source:Version}\n' libabsl20220623)
# Built already, from the version installed now.
[ -f "$out/$lib" ] && [ "$(cat "$out/version" 2>/dev/null)" = "$package $version" ] && exit 0

sudo=""
[ "$(id -u)" -ne 0 ] && sudo="sudo"
work="$dir/tsan-abseil"
rm -rf "$work"
mkdir -p "$work" "$out"
cd "$work"
if ! apt-get source -qq --only-source "$package=$version" >/dev/null 2>&1; then
  # Debian's source archive, beside the binary one the machine already uses: the same entries
  # as deb-src, in a file of their own (kept: later runs fetch from it).
  if [ -f /etc/apt/sources.list.d/debian.sources ]; then
    sed 's/^Types: deb$/Types: deb-src/' /etc/apt/sources.list.d/debian.sources |
      $sudo tee /etc/apt/sources.list.d/uwb-deb-src.sources >/dev/null
  elif grep -q '^deb ' /etc/apt/sources.list 2>/dev/null; then
    grep '^deb ' /etc/apt/sources.list | sed 's/^deb /deb-src /' |
      $sudo tee /etc/apt/sources.list.d/uwb-deb-src.list >/dev/null
  else
    echo "tsan-abseil.sh: no Debian archive in /etc/apt/sources.list.d/debian.sources or" \
      "/etc/apt/sources.list to take the deb-src entries from" >&2
    exit 1
  fi
  $sudo apt-get update -qq
  apt-get source -qq --only-source "$package=$version" >/dev/null 2>&1 || {
    echo "tsan-abseil.sh: cannot fetch the source of $package $version (the installed" \
      "libabsl20220623) from Debian's archive; after an upgrade of the archive," \
      "apt-get install libabsl20220623 libabsl-dev brings the version it has the source of" >&2
    exit 1
  }
fi
src=$(find "$work" -maxdepth 1 -type d -name "$package-*" | head -1)
CC=clang CXX=clang++ cmake -S "$src" -B "$work/build" -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_CXX_STANDARD=17 -DBUILD_SHARED_LIBS=ON -DBUILD_TESTING=OFF \
  -DCMAKE_C_FLAGS="-fsanitize=thread" -DCMAKE_CXX_FLAGS="-fsanitize=thread" \
  -DCMAKE_SHARED_LINKER_FLAGS="-fsanitize=thread" >/dev/null
cmake --build "$work/build" -j"$(nproc)" --target synchronization >/dev/null
cp -L "$work/build/absl/synchronization/$lib" "$out/"
echo "$package $version" >"$out/version"
rm -rf "$work"
echo "tsan-abseil.sh: $out/$lib built from $package $version"
