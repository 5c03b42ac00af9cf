#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# The whole test suite, what CI runs: installs what is missing, builds
# everything and runs every test with CTest, then a short pass of each fuzz
# target (scripts/fuzz.sh 30), then the suite again under AddressSanitizer
# + UndefinedBehaviorSanitizer and under ThreadSanitizer
# (scripts/sanitize.sh). Tests that need ../shared skip when it is absent.
# A stage that fails ends the run.
#
#   scripts/test.sh                   # everything (48 minutes on 2 cores)
#   scripts/test.sh --no-sanitizers   # the release suite and the fuzz pass only
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
sanitizers=1
for arg in "$@"; do
  case "$arg" in
    --no-sanitizers) sanitizers=0 ;;
    *) echo "test.sh: unknown argument \"$arg\" (--no-sanitizers)" >&2; exit 2 ;;
  esac
done
"$root/scripts/build.sh"
(cd "$root/build" && ctest --output-on-failure -j "$(nproc)" --timeout 300)
"$root/scripts/fuzz.sh" 30
if ((sanitizers)); then
  "$root/scripts/sanitize.sh"
fi
