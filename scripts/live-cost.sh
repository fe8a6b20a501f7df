#!/usr/bin/env bash
# What `sbw run --live` costs (docs/live.md): N rounds of the same run without --live, with
# --live and a client subscribed to every channel (scripts/live-client.py, the run held until
# it subscribed), and with --live and no client, alternating; release build. Prints one line per run: mode, live or not, wall time of the
# cycle loop, late cycles, and the summary's live counts.
# Usage: scripts/live-cost.sh MODE DURATION_S N [SBW]
set -euo pipefail
mode=${1:-lockstep}; dur=${2:-20}; n=${3:-5}
here=$(cd "$(dirname "$0")/.." && pwd)
sbw=${4:-$here/target/release/sbw}
cd "$here"
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
port=$((20000 + RANDOM % 20000))
summary() {
  python3 -c 'import json,sys; s=json.load(open(sys.argv[1])); print(sys.argv[2], sys.argv[3], "wall_s=%.4f" % s["wall_time_s"], "late_cycles=%s" % s["late_cycles"], "live=%s" % json.dumps(s.get("live")))' "$1" "$mode" "$2"
}
for i in $(seq "$n"); do
  "$sbw" run scenarios/lane-change.toml --mode "$mode" --duration "$dur" --no-plots -q --out "$out/off$i" >/dev/null || true
  summary "$out/off$i/summary.json" off
  python3 "$here/scripts/live-client.py" "127.0.0.1:$port" 30 >"$out/client$i.json" &
  client=$!
  "$sbw" run scenarios/lane-change.toml --mode "$mode" --duration "$dur" --no-plots -q --out "$out/on$i" \
    --live "127.0.0.1:$port" --live-wait 30 >/dev/null 2>"$out/on$i.err" || true
  wait "$client"
  summary "$out/on$i/summary.json" "on  client=$(cat "$out/client$i.json")"
  "$sbw" run scenarios/lane-change.toml --mode "$mode" --duration "$dur" --no-plots -q --out "$out/idle$i" \
    --live "127.0.0.1:$port" >/dev/null 2>"$out/idle$i.err" || true
  summary "$out/idle$i/summary.json" "idle (no client)"
done
