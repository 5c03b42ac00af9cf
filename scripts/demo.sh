#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# The main job on the embedded defaults: builds what is needed, starts
# diverlinkd on a free loopback port and runs the whole system on the
# built-in sim episode (config/scenarios/demo.textproto): the pilot streams
# what the simulated Aqua's camera sees, the robot follows a swimming
# diver, the diver stops, turns and signs STOP HOVER 2 GO, and the robot
# hovers 20 s. The console shows the session live meanwhile (a screen on a
# terminal, a line per result otherwise) and records it as an annotated
# video. Ends with the pilot's summary and the paths of the video, plots
# and logs; exits non-zero when the robot did not execute an instruction.
#
# In place of the scenario it takes a user's own video file or folder of
# images: the pilot then streams that footage in real time as a dry run
# (no robot: its commands go nowhere), and the console records it the same.
#
#   scripts/demo.sh                      # the built-in episode
#   scripts/demo.sh path/to/scenario.textproto
#   scripts/demo.sh path/to/dive.mp4     # or path/to/frames/
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
input=${1:-$root/config/scenarios/demo.textproto}
if [[ ! -e "$input" ]]; then
  echo "demo: $input: no such file or folder" >&2
  exit 2
fi
input=$(realpath "$input")
if [[ -d "$input" ]]; then
  camera="dir:$input"
elif [[ "$input" == *.textproto ]]; then
  camera="sim:$input"
else
  camera="file:$input"
fi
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

echo "demo: diverlinkd on $server; the pilot's camera is $camera"
if [[ $camera == sim:* ]]; then
  pilot_args=(--link=sim --report_dir="$out_dir")
else
  pilot_args=(--link=none)
fi
"$root/build/client/pilot/diverlink-pilot" --server="$server" --session_id="$session" \
  --camera="$camera" "${pilot_args[@]}" \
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
"$root/build/client/console/diverlink-console" --server="$server" watch "$session" \
  --record="$out_dir/console.avi" 2> "$out_dir/console.log" \
  || echo "demo: the console stopped: $(tail -n 1 "$out_dir/console.log")" >&2
wait "$closer_pid" || true
pilot_status=0
wait "$pilot_pid" || pilot_status=$?
pilot_pid=""

echo
echo "demo: $(cat "$out_dir/summary.txt")"
if [[ -s "$out_dir/console.avi" ]]; then
  echo "demo: annotated video $out_dir/console.avi"
fi
if [[ $camera == sim:* ]]; then
  echo "demo: plots $out_dir/errors.png $out_dir/commands.png"
  echo "demo: records $out_dir/frames.csv $out_dir/ticks.csv"
fi
echo "demo: logs $out_dir/pilot.jsonl $out_dir/console.log $out_dir/diverlinkd.log"
if [[ $pilot_status -ne 0 ]]; then
  echo "demo: the pilot failed" >&2
  exit 1
fi
if [[ $camera != sim:* ]]; then
  echo "demo: a dry run on $input (no robot attached)"
  exit 0
fi
if ! grep -q '"event":"instruction"' "$out_dir/pilot.jsonl"; then
  echo "demo: the robot executed no instruction" >&2
  exit 1
fi
echo "demo: the robot followed the diver and executed: $(grep -o '"event":"instruction","id":[0-9]*,"text":"[^"]*"' "$out_dir/pilot.jsonl" | sed 's/.*"text":"//; s/"$//' | paste -sd ',' -)"
