#!/usr/bin/env bash
# The refactoring guard: SHA-256 of `signals.csv` of every bundled scenario, in lockstep and
# in-process mode (process-fault scenarios only in lockstep: in-process runs refuse them).
#
#   scripts/signals-hashes.sh            # print the table
#   scripts/signals-hashes.sh --write    # store it in scripts/signals.sha256 (before a change)
#   scripts/signals-hashes.sh --check    # compare with scripts/signals.sha256; exit 1 on a difference
#
# A restructuring must leave the table unchanged. A change that alters the numbers on purpose
# re-writes the file in its own commit and says why, with figures. The stored hashes are those of
# this project's development machine (x86-64 with AVX, glibc): glibc chooses its exp/sin variants
# at run time, so another CPU may give other last bits (docs/model.md).
set -euo pipefail
cd "$(dirname "$0")/.."
SBW=${SBW:-target/release/sbw}
TABLE=scripts/signals.sha256
[[ -x $SBW ]] || cargo build --release -p supervisor -q
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

table() {
  for f in scenarios/*.toml; do
    name=$(basename "$f" .toml)
    # A scenario whose participant is another program (a `command`) is left out: its bits
    # are that program's, and it needs that program's environment.
    grep -q '^command *=' "$f" && continue
    for mode in lockstep inprocess; do
      out="$tmp/$name-$mode"
      set +e
      "$SBW" run "$f" --mode "$mode" --out "$out" --no-plots -q >"$tmp/log" 2>&1
      status=$?
      set -e
      if [[ $status -eq 2 ]]; then
        # Refused for this mode (process faults need processes): part of the table too.
        echo "$name $mode refused"
      elif [[ -f $out/signals.csv ]]; then
        echo "$name $mode $(sha256sum "$out/signals.csv" | cut -d' ' -f1)"
      else
        echo "error: $f in $mode wrote no signals.csv (exit $status):" >&2
        cat "$tmp/log" >&2
        exit 1
      fi
    done
  done
}

case "${1:-}" in
  --write) table >"$TABLE"; cat "$TABLE" ;;
  --check)
    table >"$tmp/now"
    if diff -u "$TABLE" "$tmp/now"; then
      echo "signals.csv of every bundled scenario unchanged ($(wc -l <"$TABLE") runs)"
    else
      echo "signals.csv changed (- stored, + now)" >&2
      exit 1
    fi
    ;;
  "") table ;;
  *) echo "usage: $0 [--write|--check]" >&2; exit 2 ;;
esac
