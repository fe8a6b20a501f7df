#!/bin/bash
# A fault campaign over machines with GNU parallel and ssh: one shard per job slot, then the
# merge. The campaign directory must be on a filesystem every host sees (NFS), at the same path,
# and every host needs `sbw` on its PATH and the repository at the same place.
#
#   examples/cluster/gnu-parallel.sh campaigns/fault-matrix-1000.toml 8 host1,host2,host3,host4
#
# A shard that fails (host lost) is run again by --retries on another host and resumes from
# its journal; rerunning the whole line also resumes every unfinished shard.
set -euo pipefail
CAMPAIGN=${1:?usage: gnu-parallel.sh CAMPAIGN.toml N HOSTS}
N=${2:?number of shards}
HOSTS=${3:?comma-separated ssh hosts}
OUT=${OUT:-$PWD/runs/$(basename "$CAMPAIGN" .toml)-parallel}
mkdir -p "$OUT"

# One job per shard, one job slot per host (each shard uses the host's cores with --jobs).
seq 1 "$N" | parallel --sshlogin "$HOSTS" -j1 --retries 3 --workdir "$PWD" --joblog "$OUT/parallel.log" \
  "sbw campaign $CAMPAIGN --shard {}/$N --resume --out $OUT/shard-{} || [ \$? -eq 1 ]"

sbw campaign merge "$OUT"/shard-* --out "$OUT/merged"
