#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Builds the libFuzzer targets (the `fuzz` preset: clang, AddressSanitizer
# and UndefinedBehaviorSanitizer) and runs each for SECONDS (default 600)
# on a working copy of its committed seed corpus (tests/fuzz/corpus/),
# two at a time. Crashes are written to build-fuzz/artifacts/ and make the
# script exit 1; the committed corpus is never changed (copy a new input
# in by hand when it is worth keeping).
#
#   scripts/fuzz.sh          # 10 minutes each
#   scripts/fuzz.sh 30       # the short pass CI runs
#   FUZZ_TARGETS=grammar scripts/fuzz.sh    # one target
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
seconds=${1:-600}
targets=(${FUZZ_TARGETS:-grammar decoder image request})
"$root/deploy/bootstrap.sh"
cd "$root"
cmake --preset fuzz > /dev/null
cmake --build build-fuzz -j "$(nproc)" --target "${targets[@]/#/fuzz_}"

work="$root/build-fuzz/fuzz-run"
rm -rf "$work"
mkdir -p "$work" "$root/build-fuzz/artifacts"
run() {
  local t=$1
  cp -r "$root/tests/fuzz/corpus/$t" "$work/$t"
  "$root/build-fuzz/tests/fuzz/fuzz_$t" "$work/$t" -max_total_time="$seconds" \
    -timeout=10 -rss_limit_mb=2048 -print_final_stats=1 \
    -artifact_prefix="$root/build-fuzz/artifacts/$t-" > "$work/$t.log" 2>&1
}
failed=0
declare -A outcome
for ((i = 0; i < ${#targets[@]}; i += 2)); do
  pids=()
  for t in "${targets[@]:i:2}"; do
    run "$t" &
    pids+=("$!:$t")
  done
  for entry in "${pids[@]}"; do
    if ! wait "${entry%%:*}"; then
      echo "fuzz: fuzz_${entry#*:} FAILED; see $work/${entry#*:}.log" >&2
      tail -n 30 "$work/${entry#*:}.log" >&2
      outcome[${entry#*:}]="FAILED (input in build-fuzz/artifacts/)"
      failed=1
    else
      outcome[${entry#*:}]="clean"
    fi
  done
done
for t in "${targets[@]}"; do
  echo "fuzz: fuzz_$t: $(grep -o 'stat::number_of_executed_units: [0-9]*' "$work/$t.log" | grep -o '[0-9]*$') runs in ${seconds} s, corpus $(ls "$work/$t" | wc -l) inputs, ${outcome[$t]}"
done
exit $failed
