#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Builds the project under the asan preset (AddressSanitizer with its leak
# checker, and UndefinedBehaviorSanitizer) and runs the test suite there.
# Tests labelled "heavy" (the closed loop's long sim run) are left to the
# release suite: under ASan it would take minutes and exercise no code the
# others do not. (No ThreadSanitizer run: docs/reliability.md says why.)
#
#   scripts/sanitize.sh
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
preset=asan
"$root/deploy/bootstrap.sh"
cd "$root"
cmake --preset "$preset" > /dev/null
cmake --build "build-$preset" -j "$(nproc)"
export ASAN_OPTIONS=detect_leaks=1:abort_on_error=1
export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
cd "build-$preset"
ctest --output-on-failure -j "$(nproc)" --timeout 600 -LE heavy
