#!/bin/bash
# A gridfuse batch as a SLURM job array: task I of N maps every N-th job of the
# manifest (gridfuse reads SLURM_ARRAY_TASK_ID / SLURM_ARRAY_TASK_COUNT itself).
#
#   sbatch --array=0-7 deploy/slurm/gridfuse-batch.sbatch            # 8 shards
#   MANIFEST=runs/nightly.jsonl OUT=/scratch/maps sbatch --array=0-31 deploy/slurm/gridfuse-batch.sbatch
#
# Every task writes into the same OUT (a shared file system): its jobs' folders and
# OUT/summary-shard-I-of-N.jsonl/.csv. When the array is done, join the summaries:
#
#   sbatch --dependency=afterany:<array job id> --wrap "gridfuse batch-merge $OUT"
#
# (afterany: a task whose batch had failed jobs exits with status 2, see below.)
# Resubmitting the same array redoes only what is missing: finished jobs are
# skipped, so a task that was preempted or hit its time limit resumes where it
# stopped. Resubmit the whole array (--array=0-7), not a part of it: the shard
# count is the array's size. batch-merge refuses shards that did not finish.
#
#SBATCH --job-name=gridfuse-batch
#SBATCH --array=0-7
#SBATCH --cpus-per-task=4
#SBATCH --mem=16G
#SBATCH --time=02:00:00
#SBATCH --output=gridfuse-batch-%A_%a.log
# With GPUs (any Vulkan adapter; `--backend auto` falls back to the CPU without one):
##SBATCH --gres=gpu:1

set -euo pipefail

MANIFEST=${MANIFEST:-runs/manifest.jsonl}
OUT=${OUT:-out/batch}
GRIDFUSE=${GRIDFUSE:-gridfuse}

# Exit status: 0 all jobs mapped (or already done), 2 some jobs failed (their errors
# are in the summary), 1 the batch itself could not run (bad manifest, no folder).
exec "$GRIDFUSE" batch \
    --manifest "$MANIFEST" \
    --out "$OUT" \
    --backend auto \
    --max-gpu-mb 4096
