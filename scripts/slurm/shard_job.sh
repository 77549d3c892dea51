#!/usr/bin/env bash
# shard_job.sh LOFLAT_COLMAP_MATCH SHARD_DIR: one task of the shard array that submit_matching.sh
# submits; it matches shard $SLURM_ARRAY_TASK_ID of SHARD_DIR's plan. Safe to requeue: a shard
# whose results are there is kept, a killed one is matched again from the start (its results
# appear only once complete).
set -euo pipefail
tool=$1 shard_dir=$2
: "${SLURM_ARRAY_TASK_ID:?shard_job.sh runs as a task of an sbatch --array job}"
echo "shard $SLURM_ARRAY_TASK_ID on $(hostname), job ${SLURM_JOB_ID:-?}, restart ${SLURM_RESTART_COUNT:-0}"
exec "$tool" --plan "$shard_dir" --shard "$SLURM_ARRAY_TASK_ID"
