#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Installs what is missing (deploy/bootstrap.sh) and builds diverlink in
# build/ (Release). Extra arguments are build targets (default: all).
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
"$root/deploy/bootstrap.sh"
mkdir -p "$root/build"
cmake -S "$root" -B "$root/build" -DCMAKE_BUILD_TYPE=Release > "$root/build/configure.log" 2>&1 ||
  { cat "$root/build/configure.log" >&2; exit 1; }
targets=()
for t in "$@"; do targets+=(--target "$t"); done
cmake --build "$root/build" -j "$(nproc)" "${targets[@]}"
