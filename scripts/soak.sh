#!/usr/bin/env bash
# Opt-in soak test of sbw-cosim (issue 7, item 8; not part of CI): one long realtime run of a
# bundled scenario, with the resident memory and the open file descriptors of the supervisor
# and of each participant sampled from /proc every few seconds. At the end it checks that
#   - the participants' memory is flat and no process's file-descriptor count grows,
#   - the cycle count equals the simulated time (cycles = duration / period + 1, one row each),
#   - every deadline miss is accounted for (timing.csv flags == summary.json counts),
# and prints the samples as a table and a verdict. Exit status 0 = all checks passed.
#
#   scripts/soak.sh                      # 600 s of a lane-change-like drive, release build
#   DURATION_S=60 scripts/soak.sh        # a shorter one
#   SBW=target/debug/sbw SCENARIO=my.toml scripts/soak.sh
# Needs bash, awk and python3 (for reading summary.json and timing.csv).
#
# The supervisor keeps up to 1 000 000 rows in memory for the summary and plots (then it
# streams from the files instead), so its memory grows by a fixed amount per recorded cycle;
# the script reports that growth per 1000 cycles rather than calling it a leak.
set -euo pipefail

cd "$(dirname "$0")/.."
DURATION_S=${DURATION_S:-600}
INTERVAL_S=${INTERVAL_S:-5}
SCENARIO=${SCENARIO:-}
SBW=${SBW:-target/release/sbw}
OUT=${OUT:-runs/soak-$(date -u +%Y%m%dT%H%M%SZ)}
# Memory growth of a participant tolerated between the first sample after warm-up and the
# last one [kB] (allocator noise, page-cache accounting).
FLAT_KB=${FLAT_KB:-1024}
WARMUP_S=${WARMUP_S:-20}

if [ ! -x "$SBW" ]; then
    echo "building $SBW ..."
    cargo build --release -p supervisor --bin sbw
fi
mkdir -p "$(dirname "$OUT")"
if [ -z "$SCENARIO" ]; then
    # The bundled lane change's physics without its pass/fail criteria: a soak judges the
    # runtime, and a 10-minute drive is not the 5-second manoeuvre the criteria describe.
    SCENARIO="$OUT.scenario.toml"
    cat >"$SCENARIO" <<'TOML'
# soak: the lane change of scenarios/lane-change.toml, repeated every 6 s, no criteria
name = "soak"
duration_s = 600.0
seed = 0

[timing]
mode = "realtime"
period_us = 1000

[vehicle]
params = "laden"
speed_kmh = 100.0
mu = 0.9

[ecu]
mode = "sbw-afs"

[driver]
kind = "torque-sine"
amplitude_nm = 2.0
frequency_hz = 0.2
start_s = 0.5
TOML
fi

"$SBW" run "$SCENARIO" --mode realtime --duration "$DURATION_S" --out "$OUT" -q --no-plots \
    >"$OUT.stdout" 2>"$OUT.stderr" &
SBW_PID=$!
trap 'kill "$SBW_PID" 2>/dev/null || true' INT TERM

rss_kb() { awk '/^VmRSS:/ {print $2}' "/proc/$1/status" 2>/dev/null || echo 0; }
fds() { ls "/proc/$1/fd" 2>/dev/null | wc -l; }
role_pid() { # role -> pid among the children of sbw
    local c
    for c in $(cat /proc/"$SBW_PID"/task/*/children 2>/dev/null); do
        if [ "$(tr '\0' ' ' <"/proc/$c/cmdline" 2>/dev/null | awk '{print $2}')" = "$1" ]; then
            echo "$c"
            return
        fi
    done
    echo 0
}

SAMPLES="$OUT.samples.tsv"
printf 't_s\trows\tsbw_rss_kb\tsbw_fds\tplant_rss_kb\tplant_fds\tecu_rss_kb\tecu_fds\tdriver_rss_kb\tdriver_fds\n' >"$SAMPLES"
start=$(date +%s)
declare -A PID
while kill -0 "$SBW_PID" 2>/dev/null; do
    for r in plant ecu driver; do
        if [ "${PID[$r]:-0}" = 0 ] || [ ! -d "/proc/${PID[$r]}" ]; then PID[$r]=$(role_pid "$r"); fi
    done
    now=$(($(date +%s) - start))
    rows=0
    [ -f "$OUT/signals.csv" ] && rows=$(($(wc -l <"$OUT/signals.csv") - 1))
    line="$now\t$rows\t$(rss_kb "$SBW_PID")\t$(fds "$SBW_PID")"
    for r in plant ecu driver; do
        p=${PID[$r]}
        if [ "$p" != 0 ]; then line="$line\t$(rss_kb "$p")\t$(fds "$p")"; else line="$line\t0\t0"; fi
    done
    printf '%b\n' "$line" >>"$SAMPLES"
    sleep "$INTERVAL_S"
done
set +e
wait "$SBW_PID"
RC=$?
set -e

echo "== samples ($SAMPLES)"
column -t -s $'\t' "$SAMPLES" 2>/dev/null || cat "$SAMPLES"
echo "== sbw exit status $RC; $(cat "$OUT.stdout" | head -1)"
FAIL=0

# Memory and descriptors: compare the first sample after warm-up with the last one that still
# saw the process.
read -r -a CHECK < <(awk -F'\t' -v w="$WARMUP_S" -v flat="$FLAT_KB" '
    NR == 1 { next }
    $1 >= w && !first_seen { first_seen = 1; for (i = 3; i <= 10; i++) a[i] = $i }
    { for (i = 3; i <= 10; i++) if ($i > 0) b[i] = $i; rows = $2 }
    END {
        bad = 0
        names[3] = "sbw"; names[5] = "plant"; names[7] = "ecu"; names[9] = "driver"
        for (i = 3; i <= 9; i += 2) {
            drss = b[i] - a[i]; dfd = b[i + 1] - a[i + 1]
            printf "%s: rss %d -> %d kB (%+d), fds %d -> %d\n", names[i], a[i], b[i], drss, a[i + 1], b[i + 1] > "/dev/stderr"
            if (dfd > 0) bad = 1
            if (i > 3 && drss > flat) bad = 1
        }
        if (!first_seen) bad = 2
        print bad
    }' "$SAMPLES" 2>"$OUT.memory.txt")
cat "$OUT.memory.txt"
case "${CHECK[0]}" in
    0) echo "memory/fds: participants flat (<= $FLAT_KB kB), no descriptor growth" ;;
    2) echo "memory/fds: run shorter than the warm-up ($WARMUP_S s): not judged" ;;
    *) echo "memory/fds: FAILED (growth above)"; FAIL=1 ;;
esac

# Cycle count vs simulated time, one whole row per cycle, misses accounted for.
if [ -f "$OUT/summary.json" ]; then
    python3 - "$OUT" "$DURATION_S" <<'EOF' || FAIL=1
import csv, json, sys
out, duration = sys.argv[1], float(sys.argv[2])
s = json.load(open(f"{out}/summary.json"))
period_s = s["period_us"] * 1e-6
want = round(duration / period_s) + 1
bad = False
print(f"cycles: {s['cycles']} recorded, {want} expected ({duration} s at {s['period_us']} us); result {s['result']}")
if s["result"] == "ok" and s["cycles"] != want:
    bad = True; print("  FAILED: cycle count differs from the simulated time")
with open(f"{out}/timing.csv") as f:
    rows = list(csv.DictReader(f))
with open(f"{out}/signals.csv") as f:
    srows = sum(1 for _ in f) - 1
if len(rows) != s["cycles"] or srows != s["cycles"]:
    bad = True; print(f"  FAILED: {srows} signal rows, {len(rows)} timing rows for {s['cycles']} cycles")
gaps = sum(1 for i, r in enumerate(rows) if int(r["cycle"]) != i)
if gaps:
    bad = True; print(f"  FAILED: {gaps} timing rows out of sequence (lost cycles)")
dropped = s.get("recorder", {}).get("dropped_records", 0)
print(f"recorder: {dropped} records dropped")
for p in ("driver", "plant", "ecu"):
    flagged = sum(1 for r in rows if r[f"{p}_deadline_miss"] not in ("0", ""))
    counted = s["timing"][p]["deadline_misses"]
    state = "ok" if flagged == counted else "FAILED"
    if flagged != counted:
        bad = True
    print(f"{p}: {counted} deadline misses in summary.json, {flagged} flagged rows in timing.csv: {state}")
    print(f"   wake latency p50/p99/max {s['timing'][p]['wake_latency_us']['p50']}/{s['timing'][p]['wake_latency_us']['p99']}/{s['timing'][p]['wake_latency_us']['max']} us")
hb = s["timing"].get("host_baseline") or {}
if hb:
    w = hb["wake_latency_us"]
    print(f"host baseline wake latency p50/p99/max {w['p50']}/{w['p99']}/{w['max']} us")
print(f"late cycles: {s.get('late_cycles')}, input-missing cycles: {s.get('input_missing_cycles')}")
sys.exit(1 if bad else 0)
EOF
else
    echo "no summary.json: the run did not finish"; FAIL=1
fi
[ "$RC" = 0 ] || { echo "sbw exited with $RC (see $OUT.stderr)"; FAIL=1; }
if [ "$FAIL" = 0 ]; then echo "SOAK PASSED: $OUT"; else echo "SOAK FAILED: $OUT"; fi
exit "$FAIL"
