#!/usr/bin/env bash
# submit_matching.sh: sharded loflat_colmap_match on a Slurm cluster, submitted as one chain.
#
#   submit_matching.sh --database DB --image_path DIR --shard_dir DIR --shards N [options]
#                      [-- loflat_colmap_match options for the plan, e.g. --pairs retrieval:30]
#   submit_matching.sh --resume --shard_dir DIR
#
# The first form registers the images and writes the plan here (loflat_colmap_match --plan, which
# also computes retrieval descriptors if --pairs asks for them), then submits
#   1. one `sbatch --array=0-(N-1)` job, a task per shard (--cpus-per-task, --mem from the plan's
#      own estimate of the largest shard's peak, --requeue: a requeued shard starts again, a
#      finished one is kept);
#   2. the merge, --dependency=afterok on the array (cancelled if a shard fails);
#   3. with --mapper, `colmap mapper`, or `colmap hierarchical_mapper` above --hierarchical_above
#      images, --dependency=afterok on the merge.
# and prints one line per job: "shards JOBID", "merge JOBID", "mapper JOBID".
# --resume, after a shard was cancelled or failed: cancels the chain's jobs still waiting, then
# submits the shards without results (with the first submission's settings) and a new merge and
# mapper.
#
# Options: --cpus C (per shard and for the merge and mapper; default 4; the plan records
# --threads C, so every shard matches with C threads), --merge_mem_mb MB (default 4096),
# --mapper none|auto|mapper|hierarchical_mapper (default none; auto picks by image count),
# --hierarchical_above N (default 300), --sparse_dir DIR (default: beside the database),
# --tool PATH (loflat_colmap_match; default: beside this script's build/bin, else on PATH),
# --colmap PATH, --sbatch_option OPT (repeatable, given to every sbatch: --partition=..., --time=...),
# --print_only (print the sbatch command lines instead of submitting; the plan is still made).
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
die() { echo "submit_matching.sh: error: $*" >&2; exit 2; }

database="" image_path="" shard_dir="" shards="" cpus=4 merge_mem_mb=4096 mapper=none
hierarchical_above=300 sparse_dir="" tool="" colmap=colmap print_only=0 resume=0
sbatch_options=() plan_options=()
while [ $# -gt 0 ]; do
  case "$1" in
    --database) database=$2; shift 2 ;;
    --image_path) image_path=$2; shift 2 ;;
    --shard_dir) shard_dir=$2; shift 2 ;;
    --shards) shards=$2; shift 2 ;;
    --cpus) cpus=$2; shift 2 ;;
    --merge_mem_mb) merge_mem_mb=$2; shift 2 ;;
    --mapper) mapper=$2; shift 2 ;;
    --hierarchical_above) hierarchical_above=$2; shift 2 ;;
    --sparse_dir) sparse_dir=$2; shift 2 ;;
    --tool) tool=$2; shift 2 ;;
    --colmap) colmap=$2; shift 2 ;;
    --sbatch_option) sbatch_options+=("$2"); shift 2 ;;
    --print_only) print_only=1; shift ;;
    --resume) resume=1; shift ;;
    --) shift; plan_options=("$@"); break ;;
    *) die "unknown option '$1' (see the comment at the top of this script)" ;;
  esac
done
[ -n "$shard_dir" ] || die "--shard_dir is required"
positive() { [[ "$2" =~ ^[1-9][0-9]*$ ]] || die "$1 must be a positive integer, not '$2'"; }

# The settings of a submission, kept in the shard folder for --resume.
settings=$shard_dir/slurm/submission.env
if [ "$resume" = 1 ]; then
  [ -f "$settings" ] || die "'$settings' is missing: nothing was submitted from '$shard_dir'"
  # shellcheck disable=SC1090
  source "$settings"
else
  [ -n "$database" ] || die "--database is required"
  [ -n "$image_path" ] || die "--image_path is required"
  [ -n "$shards" ] || die "--shards is required"
  positive --shards "$shards"
  positive --cpus "$cpus"
  positive --merge_mem_mb "$merge_mem_mb"
  positive --hierarchical_above "$hierarchical_above"
  case "$mapper" in none|auto|mapper|hierarchical_mapper) ;; *) die "--mapper must be none, auto, mapper or hierarchical_mapper, not '$mapper'" ;; esac
  if [ -z "$tool" ]; then
    tool=$here/../../build/bin/loflat_colmap_match
    [ -x "$tool" ] || tool=$(command -v loflat_colmap_match || true)
  fi
  [ -n "$tool" ] && [ -x "$tool" ] || die "loflat_colmap_match not found; pass --tool PATH"
  tool=$(cd "$(dirname "$tool")" && pwd)/$(basename "$tool")
  mkdir -p "$shard_dir/slurm"
  shard_dir=$(cd "$shard_dir" && pwd)
  database=$(cd "$(dirname "$database")" && pwd)/$(basename "$database")
  image_path=$(cd "$image_path" && pwd)
  [ -n "$sparse_dir" ] || sparse_dir=$(dirname "$database")/sparse
  settings=$shard_dir/slurm/submission.env
fi
command -v sbatch > /dev/null || [ "$print_only" = 1 ] || die "sbatch not found (install slurm-client)"

if [ "$resume" = 0 ]; then
  echo "submit_matching.sh: planning $shards shard(s) of $image_path (log: $shard_dir/slurm/plan.log)" >&2
  "$tool" "$database" --image_path "$image_path" --plan "$shard_dir" --shards "$shards" \
    --threads "$cpus" "${plan_options[@]}" > "$shard_dir/slurm/plan.log" 2>&1 ||
    { tail -n 5 "$shard_dir/slurm/plan.log" >&2; die "the plan failed (see $shard_dir/slurm/plan.log)"; }
  {
    for name in database image_path shard_dir shards cpus merge_mem_mb mapper hierarchical_above \
                sparse_dir tool colmap; do
      printf '%s=%q\n' "$name" "${!name}"
    done
    printf 'sbatch_options=('
    [ ${#sbatch_options[@]} -eq 0 ] || printf '%q ' "${sbatch_options[@]}"
    printf ')\n'
  } > "$settings"
fi

plan=$shard_dir/plan.txt
[ -f "$plan" ] || die "no plan in '$shard_dir'"
# Memory per shard task: the plan's estimate of the largest shard's peak, plus a quarter.
peak=$(awk '$1 == "shard_memory" && $3 > m { m = $3 } END { print m + 0 }' "$plan")
mem_mb=$(( (peak * 5 / 4 + 1048575) / 1048576 ))
[ "$mem_mb" -ge 512 ] || mem_mb=512
images=$(awk '$1 == "images" { print $2; exit }' "$plan")
if [ "$mapper" = auto ]; then
  if [ "$images" -gt "$hierarchical_above" ]; then mapper=hierarchical_mapper; else mapper=mapper; fi
fi

# The shards to submit: all, or with --resume those without results.
array=""
for ((k = 0; k < shards; k++)); do
  [ "$resume" = 1 ] && [ -e "$(printf '%s/shard-%05d.matches' "$shard_dir" "$k")" ] && continue
  array+="${array:+,}$k"
done
[ "$resume" = 1 ] || array="0-$((shards - 1))"

jobs_file=$shard_dir/slurm/jobs.txt
if [ "$resume" = 1 ] && [ -f "$jobs_file" ] && command -v scancel > /dev/null; then
  # The old chain's merge and mapper if they still wait (their dependency can no longer be met);
  # shards still running are left alone.
  while read -r kind old; do
    [ "$kind" = shards ] || scancel --state=PENDING "$old" 2> /dev/null || true
  done < "$jobs_file"
fi

logs=$shard_dir/slurm
common=(--parsable --cpus-per-task="$cpus" "${sbatch_options[@]+"${sbatch_options[@]}"}")
submit() {
  if [ "$print_only" = 1 ]; then
    { printf 'sbatch'; printf ' %q' "$@"; printf '\n'; } >&2
    local arg
    for arg in "$@"; do [[ "$arg" != --job-name=* ]] || echo "<${arg#--job-name=}>"; done
  else
    sbatch "$@"
  fi
}
out=()
dependency=()
if [ -n "$array" ]; then
  shard_job=$(submit "${common[@]}" --array="$array" --mem="${mem_mb}M" --requeue \
    --open-mode=append --job-name=loflat-shards --output="$logs/shard-%a.out" \
    "$here/shard_job.sh" "$tool" "$shard_dir")
  out+=("shards $shard_job")
  dependency=(--dependency="afterok:$shard_job" --kill-on-invalid-dep=yes)
fi
merge_job=$(submit "${common[@]}" "${dependency[@]+"${dependency[@]}"}" --mem="${merge_mem_mb}M" \
  --requeue --open-mode=append --job-name=loflat-merge --output="$logs/merge.out" \
  "$here/merge_job.sh" "$tool" "$shard_dir")
out+=("merge $merge_job")
if [ "$mapper" != none ]; then
  mapper_job=$(submit "${common[@]}" --dependency="afterok:$merge_job" --kill-on-invalid-dep=yes \
    --mem="${merge_mem_mb}M" --job-name=loflat-mapper --output="$logs/mapper.out" \
    "$here/mapper_job.sh" "$colmap" "$mapper" "$database" "$image_path" "$sparse_dir" "$cpus")
  out+=("mapper $mapper_job")
fi
[ "$print_only" = 1 ] || printf '%s\n' "${out[@]}" > "$jobs_file"
printf '%s\n' "${out[@]}"
