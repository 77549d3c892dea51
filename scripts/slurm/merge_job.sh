#!/usr/bin/env bash
# merge_job.sh LOFLAT_COLMAP_MATCH SHARD_DIR: the merge that submit_matching.sh submits after the
# shard array: keypoint merging, verification and the database writes (resumable if requeued).
set -euo pipefail
tool=$1 shard_dir=$2
echo "merge of $shard_dir on $(hostname), job ${SLURM_JOB_ID:-?}"
exec "$tool" --merge "$shard_dir" --wait
