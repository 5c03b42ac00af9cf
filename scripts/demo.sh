#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# The main job on the embedded defaults: builds what is needed, starts
# diverlinkd on a free loopback port and runs the whole system on the
# built-in sim episode (config/scenarios/demo.textproto): the pilot streams
# what the simulated Aqua's camera sees, the robot follows a swimming
# diver, the diver stops, turns and signs STOP HOVER 2 GO, and the robot
# hovers 20 s. The console shows the session live meanwhile (a screen on a
# terminal, a line per result otherwise). Ends with the pilot's summary and
# the paths of its plots and log; exits non-zero when the robot did not
# execute an instruction.
#
#   scripts/demo.sh                      # the built-in episode
#   scripts/demo.sh path/to/scenario.textproto
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
scenario=${1:-$root/config/scenarios/demo.textproto}
"$root/scripts/build.sh" diverlinkd diverlink-pilot diverlink-console

out_dir="$root/build/demo"
rm -rf "$out_dir"
mkdir -p "$out_dir"
run_dir=$(mktemp -d)
server_pid=""
pilot_pid=""
cleanup() {
  for pid in "$pilot_pid" "$server_pid"; do
    if [[ -n "$pid" ]] && kill -0 "$pid" 2>/dev/null; then
      kill -TERM "$pid"
      wait "$pid" || true
    fi
  done
  rm -rf "$run_dir"
}
trap cleanup EXIT

"$root/build/server/diverlinkd" --listen=127.0.0.1:0 --port_file="$run_dir/port" \
  2> "$out_dir/diverlinkd.log" &
server_pid=$!
for _ in $(seq 100); do
  [[ -s "$run_dir/port" ]] && break
  kill -0 "$server_pid" 2>/dev/null || { echo "demo: diverlinkd did not start" >&2; exit 1; }
  sleep 0.1
done
[[ -s "$run_dir/port" ]] || { echo "demo: diverlinkd did not start in 10 s" >&2; exit 1; }
server="127.0.0.1:$(cat "$run_dir/port")"
session="demo-$$"

echo "demo: diverlinkd on $server; the pilot runs $scenario"
"$root/build/client/pilot/diverlink-pilot" --server="$server" --session_id="$session" \
  --camera="sim:$scenario" --link=sim --report_dir="$out_dir" \
  --log="$out_dir/pilot.jsonl" --quiet > "$out_dir/summary.txt" 2>&1 &
pilot_pid=$!

# The console watches until the session is closed, which happens when the
# pilot is done.
for _ in $(seq 100); do
  "$root/build/client/console/diverlink-console" --server="$server" list 2>/dev/null \
    | grep -q "^$session " && break
  sleep 0.1
done
(
  while kill -0 "$pilot_pid" 2>/dev/null; do sleep 0.2; done
  "$root/build/client/console/diverlink-console" --server="$server" close "$session" > /dev/null
) &
closer_pid=$!
"$root/build/client/console/diverlink-console" --server="$server" watch "$session" || true
wait "$closer_pid" || true
pilot_status=0
wait "$pilot_pid" || pilot_status=$?
pilot_pid=""

echo
echo "demo: $(cat "$out_dir/summary.txt")"
echo "demo: plots $out_dir/errors.png $out_dir/commands.png"
echo "demo: records $out_dir/frames.csv $out_dir/ticks.csv; pilot log $out_dir/pilot.jsonl"
if [[ $pilot_status -ne 0 ]]; then
  echo "demo: the pilot failed" >&2
  exit 1
fi
if ! grep -q '"event":"instruction"' "$out_dir/pilot.jsonl"; then
  echo "demo: the robot executed no instruction" >&2
  exit 1
fi
echo "demo: the robot followed the diver and executed: $(grep -o '"event":"instruction","id":[0-9]*,"text":"[^"]*"' "$out_dir/pilot.jsonl" | sed 's/.*"text":"//; s/"$//' | paste -sd ',' -)"
