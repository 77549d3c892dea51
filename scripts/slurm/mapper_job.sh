#!/usr/bin/env bash
# mapper_job.sh COLMAP MODE DATABASE IMAGE_PATH SPARSE_DIR THREADS: the reconstruction after the
# merge; MODE is `mapper` or `hierarchical_mapper` (COLMAP 3.8's, for large collections).
set -euo pipefail
colmap=$1 mode=$2 database=$3 images=$4 sparse=$5 threads=$6
mkdir -p "$sparse"
echo "colmap $mode on $(hostname), job ${SLURM_JOB_ID:-?}"
case "$mode" in
  mapper)
    exec "$colmap" mapper --database_path "$database" --image_path "$images" \
      --output_path "$sparse" --Mapper.num_threads "$threads" ;;
  hierarchical_mapper)
    exec "$colmap" hierarchical_mapper --database_path "$database" --image_path "$images" \
      --output_path "$sparse" --num_workers "$threads" ;;
  *) echo "mapper_job.sh: unknown mode '$mode'" >&2; exit 2 ;;
esac
