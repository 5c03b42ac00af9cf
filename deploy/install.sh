#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Builds diverlink's programs (Release, without tests and benchmarks) and
# installs them under PREFIX: binaries, configs, grammars, models, docs and
# the systemd units (layout: deploy/CMakeLists.txt, docs/deploy.md).
#
#   deploy/install.sh [PREFIX] [BUILD_DIR]
#
# PREFIX defaults to /usr/local. With BUILD_DIR, an existing build is
# installed as it is (the tests do this with build/); without it, a fresh
# build-install/ is configured and built. The container image runs this
# script. Packages: deploy/bootstrap.sh build.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
prefix=${1:-/usr/local}
build=${2:-}
if [[ -z $build ]]; then
  build="$root/build-install"
  cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=Release \
    -DDIVERLINK_BUILD_TESTS=OFF -DDIVERLINK_BUILD_BENCHMARKS=OFF
  cmake --build "$build" -j "$(nproc)"
elif [[ ! -f $build/CMakeCache.txt ]]; then
  echo "install.sh: $build is not a configured build folder" >&2
  exit 2
fi
cmake --install "$build" --prefix "$prefix"
