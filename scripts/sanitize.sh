#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Builds the project under sanitizer presets and runs the test suite under
# each: asan (AddressSanitizer with its leak checker, and
# UndefinedBehaviorSanitizer) and tsan (ThreadSanitizer, with the
# suppressions of tests/tsan.supp for Debian's uninstrumented libraries).
# Any report fails the test it comes from. scripts/test.sh (CI) ends with
# this. Tests labelled "heavy" (the closed loop's 190 s of sim) are left to
# the release suite: under a sanitizer it takes 8 minutes or more and runs
# no code the others do not. The tsan suite also leaves out the
# "transport" copies of the server suite (over TLS and mTLS): what they add
# is gRPC's own code. Both pass under the sanitizers when run by hand
# (docs/reliability.md says how).
#
#   scripts/sanitize.sh [asan|tsan ...]    (default: both)
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
presets=("$@")
[[ ${#presets[@]} -gt 0 ]] || presets=(asan tsan)
"$root/deploy/bootstrap.sh"
export ASAN_OPTIONS=detect_leaks=1:abort_on_error=1
export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
# ignore_noninstrumented_modules: an access that an interceptor (memcpy,
# free) makes for one of Debian's uninstrumented libraries is theirs, not
# diverlink's; TSan cannot see those libraries' own synchronisation.
export TSAN_OPTIONS="halt_on_error=1:second_deadlock_stack=1:ignore_noninstrumented_modules=1:suppressions=$root/tests/tsan.supp"
for preset in "${presets[@]}"; do
  case "$preset" in
    asan) skip=heavy ;;
    tsan) skip='heavy|transport' ;;
    *) echo "sanitize.sh: unknown preset \"$preset\" (asan or tsan)" >&2; exit 2 ;;
  esac
  cd "$root"
  cmake --preset "$preset" > /dev/null
  cmake --build "build-$preset" -j "$(nproc)"
  (cd "build-$preset" &&
    ctest --output-on-failure -j "$(nproc)" --timeout 900 -LE "$skip")
done
