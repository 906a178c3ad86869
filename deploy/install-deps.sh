#!/usr/bin/env bash
# Installs the Debian 12 packages the project builds and runs with, if any are missing.
# Safe to run repeatedly: it does nothing when everything is present.
set -euo pipefail

packages=(
  cmake g++ make pkg-config clang-format
  libeigen3-dev
  libgrpc++-dev protobuf-compiler-grpc libprotobuf-dev protobuf-compiler
  libsqlite3-dev sqlite3 libssl-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  libssl-dev openssl
  libmosquitto-dev mosquitto mosquitto-clients python3
  libboost1.81-dev                  # the HTTP listener: Boost.Beast on Asio (header-only)
  libcpp-httplib-dev                # the tests' HTTP client
  python3-prometheus-client
  libnghttp2-dev
  clang libclang-rt-14-dev
  dpkg-dev
  chromium
)
# The browser test (tests/browser) drives chromium with playwright-core from npm; a machine
# with Node.js from elsewhere already has npm, so Debian's is added only when there is none.
command -v npm >/dev/null || packages+=(npm)

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
[ ${#missing[@]} -eq 0 ] && exit 0

echo "installing missing packages: ${missing[*]}"
sudo=""
[ "$(id -u)" -ne 0 ] && sudo="sudo"
$sudo apt-get update -qq
DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}"
