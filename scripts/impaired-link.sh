#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# The issue's bad link, scripted: diverlinkd, and the pilot playing 95 s of
# rendered camera through diverlink-impair with 100 +- 30 ms each way, a
# 2 Mbit/s cap and every connection cut every 30 s, its commands going to a
# UDP listener. Prints the pilot's closing line, the link drops and
# resumes from its log, and how the commands went while the link was down.
# Exits 1 if the pilot failed or a cut was not followed by a resume.
#
#   scripts/impaired-link.sh
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
"$root/scripts/build.sh" diverlinkd diverlink-pilot diverlink-impair diverlink-synth
work=$(mktemp -d)
pids=()
cleanup() {
  for pid in "${pids[@]}"; do kill "$pid" 2>/dev/null || true; done
  rm -rf "$work"
}
trap cleanup EXIT

"$root/build/sim/diverlink-synth" render \
  --scenario="$root/config/scenarios/pool-swimmer.textproto" --frames=950 \
  --out="$work/frames" > /dev/null

wait_for_port() {  # FILE
  for _ in $(seq 100); do
    [[ -s "$1" ]] && return 0
    sleep 0.1
  done
  echo "impaired-link: $1 never appeared" >&2
  exit 1
}
"$root/build/server/diverlinkd" --listen=127.0.0.1:0 --port_file="$work/server.port" \
  2> "$work/diverlinkd.log" &
pids+=($!)
wait_for_port "$work/server.port"
"$root/build/tests/diverlink-impair" --target="127.0.0.1:$(cat "$work/server.port")" \
  --listen=127.0.0.1:0 --port_file="$work/proxy.port" --latency_ms=100 --jitter_ms=30 \
  --rate_kbit=2000 --cut_every_s=30 2> "$work/impair.log" &
pids+=($!)
wait_for_port "$work/proxy.port"
# The robot's end of the link: every command, one JSON object a line.
/usr/bin/python3 -c '
import socket, sys
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.bind(("127.0.0.1", 0))
open(sys.argv[1], "w").write(str(s.getsockname()[1]) + "\n")
with open(sys.argv[2], "w") as out:
    while True:
        out.write(s.recv(1024).decode() + "\n")
        out.flush()
' "$work/robot.port" "$work/commands.jsonl" &
pids+=($!)
wait_for_port "$work/robot.port"

echo "impaired-link: 95 s of camera through 100 +- 30 ms, 2 Mbit/s, a cut every 30 s"
"$root/build/client/pilot/diverlink-pilot" --server="127.0.0.1:$(cat "$work/proxy.port")" \
  --camera="dir:$work/frames" --link="udp:127.0.0.1:$(cat "$work/robot.port")" \
  --session_id=impaired --log="$work/pilot.jsonl" --quiet > "$work/summary.txt"
sleep 0.5
drops=$(grep -c '"event":"link_dropped"' "$work/pilot.jsonl" || true)
resumes=$(grep -c '"resumed":true' "$work/pilot.jsonl" || true)
echo "impaired-link: pilot: $(cat "$work/summary.txt")"
echo "impaired-link: cuts by the proxy $(grep -c cutting "$work/impair.log" || true), link drops $drops, resumed sessions $resumes"
/usr/bin/python3 - "$work/commands.jsonl" <<'PY'
import json, sys
cmds = [json.loads(l) for l in open(sys.argv[1]) if l.strip()]
moving = [any(c[k] != 0 for k in ("pitch", "yaw", "heave", "speed")) for c in cmds]
hover_runs = sum(1 for a, b in zip(moving, moving[1:]) if a and not b)
print(f"impaired-link: {len(cmds)} commands, {sum(moving)} moving, "
      f"{hover_runs} times from moving to hover, last {'moving' if moving[-1] else 'hover'}")
PY
if [[ $drops -lt 1 || $resumes -ne $drops ]]; then
  echo "impaired-link: a cut was not followed by a resume" >&2
  exit 1
fi
