#!/bin/bash
# A fault campaign as a Slurm job array: one array task per shard, then one merge job.
#
#   sbatch --array=1-8 examples/cluster/slurm-campaign.sh campaigns/fault-matrix-1000.toml
#
# Each task runs `sbw campaign FILE --shard K/N --out OUT/shard-K`; N is the array's size.
# A task that is pre-empted or killed (time limit, node failure) finishes where it stopped
# when it runs again: `--resume` runs only the variants without a row in its directory.
# After the array, submit the merge with a dependency (printed below by task 1):
#
#   sbatch --dependency=afterok:<array job id> --wrap \
#     "sbw campaign merge OUT/shard-* --out OUT/merged"
#
#SBATCH --job-name=sbw-campaign
#SBATCH --cpus-per-task=2
#SBATCH --mem=512M
#SBATCH --time=01:00:00
#SBATCH --requeue
#SBATCH --output=sbw-campaign-%A_%a.log
set -euo pipefail

CAMPAIGN=${1:?usage: sbatch --array=1-N slurm-campaign.sh CAMPAIGN.toml [OUT]}
OUT=${2:-runs/$(basename "$CAMPAIGN" .toml)-$SLURM_ARRAY_JOB_ID}
K=$SLURM_ARRAY_TASK_ID
N=$SLURM_ARRAY_TASK_COUNT
DIR=$OUT/shard-$K

mkdir -p "$OUT"
# --resume starts an empty directory and finishes a requeued task's one, keeping every
# finished row. Exit 1 only means some variant failed its criteria: the shard is complete.
sbw campaign "$CAMPAIGN" --shard "$K/$N" --jobs "${SLURM_CPUS_PER_TASK:-2}" --resume --out "$DIR" || [ $? -eq 1 ]

if [ "$K" -eq 1 ]; then
    echo "merge after the array: sbatch --dependency=afterok:$SLURM_ARRAY_JOB_ID --wrap \"sbw campaign merge $OUT/shard-* --out $OUT/merged\""
fi
