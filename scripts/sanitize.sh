#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Builds the project under a sanitizer preset and runs the test suite
# there: asan (AddressSanitizer + UndefinedBehaviorSanitizer) or tsan
# (ThreadSanitizer). Tests labelled "heavy" (long sim runs, training) are
# left to the release suite: under a sanitizer they would take most of an
# hour and exercise no code the others do not.
#
#   scripts/sanitize.sh asan
#   scripts/sanitize.sh tsan
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
preset=${1:?usage: sanitize.sh asan|tsan}
case "$preset" in
  asan|tsan) ;;
  *) echo "sanitize: unknown preset \"$preset\" (asan or tsan)" >&2; exit 2 ;;
esac
"$root/deploy/bootstrap.sh"
cd "$root"
cmake --preset "$preset" > /dev/null
cmake --build "build-$preset" -j "$(nproc)"
export ASAN_OPTIONS=detect_leaks=1:abort_on_error=1
export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
export TSAN_OPTIONS="halt_on_error=1 second_deadlock_stack=1 suppressions=$root/tests/tsan.supp"
cd "build-$preset"
ctest --output-on-failure -j "$(nproc)" --timeout 600 -LE heavy
