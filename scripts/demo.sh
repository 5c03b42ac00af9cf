#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# The main job on the embedded defaults: builds what is needed, starts
# diverlinkd on a free loopback port, streams the built-in scripted session
# (a diver signing the six test instructions of gestures.md) through it,
# prints what comes back, and stops the server. Exits non-zero when an
# instruction did not decode as expected.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
"$root/scripts/build.sh" diverlinkd diverlink-script

run_dir=$(mktemp -d)
server_pid=""
cleanup() {
  if [[ -n "$server_pid" ]] && kill -0 "$server_pid" 2>/dev/null; then
    kill -TERM "$server_pid"
    wait "$server_pid" || true
  fi
  rm -rf "$run_dir"
}
trap cleanup EXIT

"$root/build/server/diverlinkd" --listen=127.0.0.1:0 --port_file="$run_dir/port" \
  2> >(sed -u 's/^/[diverlinkd] /' >&2) &
server_pid=$!
for _ in $(seq 100); do
  [[ -s "$run_dir/port" ]] && break
  kill -0 "$server_pid" 2>/dev/null || { echo "demo: diverlinkd did not start" >&2; exit 1; }
  sleep 0.1
done
[[ -s "$run_dir/port" ]] || { echo "demo: diverlinkd did not start in 10 s" >&2; exit 1; }

"$root/build/client/diverlink-script" --server="127.0.0.1:$(cat "$run_dir/port")"
