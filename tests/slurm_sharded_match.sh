#!/usr/bin/env bash
# slurm_sharded_match.sh BUILD_DIR WORKDIR SHARED_DIR: sharded matching through a real Slurm.
# Starts a single-node cluster on this machine (its own munged, slurmctld and slurmd, a
# slurm.conf on localhost in WORKDIR: proctrack/linuxproc, no cgroup plugins, so it runs in a
# container), submits a 3-shard run of eleven kermit photos with scripts/slurm/submit_matching.sh
# (the real sbatch), waits with squeue, reads the jobs' states with sacct, and compares the merged
# database with an unsharded run's, table for table. Twice: once with a shard killed mid-run and
# requeued by Slurm (scontrol requeue: the chain goes on), once with a shard killed by scancel
# (the merge is cancelled with it) and resubmitted with submit_matching.sh --resume; then
# loflat_reconstruct --slurm submits the chain with `colmap mapper` after it. Everything it
# started is stopped on exit, also on failure. Exits 77 (skipped), saying why, where Slurm cannot
# start or ../shared/data, the weights or sqlite3 are missing.
set -u
build=$1 work=$2 shared=$3
root=$(cd "$(dirname "$0")/.." && pwd)
tool=$build/bin/loflat_colmap_match
submit=$root/scripts/slurm/submit_matching.sh
skip() { echo "skipped: $*"; exit 77; }
for program in sbatch squeue sacct scancel scontrol sinfo slurmctld slurmd munged sqlite3; do
  command -v "$program" > /dev/null || [ -x "/usr/sbin/$program" ] ||
    skip "$program is not installed (scripts/install_deps.sh installs slurm-wlm and munge)"
done
photos=$shared/data/scenes/kermit/images
[ -d "$photos" ] || skip "no $photos"
[ -s "$root/models/DEFAULT" ] || skip "no shipped weights (models/DEFAULT)"
[ "$(id -u)" -eq 0 ] || skip "slurmd must run as root to start jobs"
PATH=$PATH:/usr/sbin

rm -rf "$work" && mkdir -p "$work"/{images,munge,state,spool,log}
cp "$photos"/*.jpg "$work/images/"
opts=(--config loflat-s --resize 320 --pairs exhaustive --batch_pairs 4)
failures=0
fail() { echo "FAIL $*"; failures=$((failures + 1)); }

# --- a single-node Slurm in $work ---
stop_cluster() {
  local pid_file pid
  for pid_file in "$work/slurmd.pid" "$work/slurmctld.pid" "$work/munge/munged.pid"; do
    [ -s "$pid_file" ] || continue
    pid=$(cat "$pid_file")
    kill "$pid" 2> /dev/null || continue
    for _ in $(seq 1 50); do kill -0 "$pid" 2> /dev/null || break; sleep 0.1; done
    kill -9 "$pid" 2> /dev/null || true
  done
}
trap stop_cluster EXIT
free_port() {
  local port
  for port in $(shuf -i 20000-59000 -n 50); do
    ss -ltnH "sport = :$port" 2> /dev/null | grep -q . || { echo "$port"; return; }
  done
  echo 0
}
dd if=/dev/urandom of="$work/munge/munge.key" bs=1024 count=1 status=none
chmod 600 "$work/munge/munge.key"
socket=$work/munge/socket
munged --force --key-file="$work/munge/munge.key" --socket="$socket" \
  --pid-file="$work/munge/munged.pid" --log-file="$work/munge/munged.log" \
  --seed-file="$work/munge/seed" > "$work/log/munged.out" 2>&1 ||
  skip "munged cannot start: $(tail -n 2 "$work/munge/munged.log" "$work/log/munged.out" 2> /dev/null | tr '\n' ' ')"
ctld_port=$(free_port) slurmd_port=$(free_port)
cat > "$work/slurm.conf" <<CONF
ClusterName=loflattest
SlurmctldHost=localhost(127.0.0.1)
SlurmctldPort=$ctld_port
SlurmdPort=$slurmd_port
AuthType=auth/munge
AuthInfo=socket=$socket
CredType=cred/munge
SlurmUser=root
SlurmdUser=root
StateSaveLocation=$work/state
SlurmdSpoolDir=$work/spool
SlurmctldPidFile=$work/slurmctld.pid
SlurmdPidFile=$work/slurmd.pid
SlurmctldLogFile=$work/log/slurmctld.log
SlurmdLogFile=$work/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/filetxt
JobCompLoc=$work/log/jobcomp.txt
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
SlurmdParameters=config_overrides
MpiDefault=none
ReturnToService=2
MinJobAge=600
SchedulerParameters=sched_interval=2
NodeName=loflatnode NodeHostname=localhost NodeAddr=127.0.0.1 CPUs=2 RealMemory=4096 State=UNKNOWN
PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF=$work/slurm.conf
slurmctld -i > "$work/log/slurmctld.out" 2>&1 ||
  skip "slurmctld cannot start: $(tail -n 3 "$work/log/slurmctld.log" "$work/log/slurmctld.out" 2> /dev/null | tr '\n' ' ')"
slurmd -N loflatnode > "$work/log/slurmd.out" 2>&1 ||
  skip "slurmd cannot start: $(tail -n 3 "$work/log/slurmd.log" "$work/log/slurmd.out" 2> /dev/null | tr '\n' ' ')"
for _ in $(seq 1 60); do
  [ "$(sinfo -h -o %t 2> /dev/null)" = idle ] && break
  sleep 0.5
done
[ "$(sinfo -h -o %t 2> /dev/null)" = idle ] ||
  skip "the Slurm node did not become idle: $(sinfo -h 2>&1 | head -1); $(tail -n 3 "$work/log/slurmd.log" 2> /dev/null | tr '\n' ' ')"
echo "ok   single-node Slurm up (slurmctld port $ctld_port, slurmd port $slurmd_port)"

# --- helpers ---
dump() {
  for table in cameras images keypoints descriptors matches two_view_geometries loflat_pairs \
               loflat_keypoint_cells loflat_settings; do
    echo "== $table"
    sqlite3 -quote "$1" "SELECT * FROM $table ORDER BY 1, 2" | md5sum
    sqlite3 "$1" "SELECT count(*) FROM $table"
  done
}
# wait_gone JOB...: until squeue lists none of the jobs (at most 100 s).
wait_gone() {
  local ids
  ids=$(IFS=,; echo "$*")
  for _ in $(seq 1 200); do
    [ -z "$(squeue -h -j "$ids" -o %i 2> /dev/null)" ] && return 0
    sleep 0.5
  done
  echo "jobs $ids still queued:"; squeue
  return 1
}
# state JOB: the job's final state from the completion records (sacct), else scontrol.
state() {
  local s
  s=$(sacct -c -n -X -j "$1" -o State 2> /dev/null | awk 'NF { s = $1 } END { print s }')
  [ -n "$s" ] || s=$(scontrol show job "$1" 2> /dev/null | sed -n 's/.*JobState=\([A-Z_]*\).*/\1/p' | head -1)
  echo "$s"
}
# wait_tmp DIR K: until shard K of DIR is running (its temporary results file exists).
wait_tmp() {
  for _ in $(seq 1 600); do
    [ -e "$(printf '%s/shard-%05d.matches.tmp' "$1" "$2")" ] && return 0
    sleep 0.05
  done
  return 1
}
job_of() { awk -v k="$2" '$1 == k { print $2 }' <<<"$1"; }

# --- the reference: one unsharded run with the threads every shard uses ---
nice -n 5 "$tool" "$work/unsharded.db" --image_path "$work/images" "${opts[@]}" --threads 1 \
  > "$work/unsharded.log" 2>&1 || { tail "$work/unsharded.log"; echo "FAIL unsharded run"; exit 1; }
dump "$work/unsharded.db" > "$work/unsharded.dump"

# --- A: a shard killed mid-run and requeued by Slurm ---
a=$work/run_a
jobs=$("$submit" --database "$a.db" --image_path "$work/images" --shard_dir "$a" --shards 3 \
  --cpus 1 --merge_mem_mb 512 --tool "$tool" -- "${opts[@]}") || { fail "A: submission"; exit 1; }
echo "$jobs" | sed 's/^/     A: /'
shards=$(job_of "$jobs" shards) merge=$(job_of "$jobs" merge)
if wait_tmp "$a" 1; then
  scontrol requeue "${shards}_1" || fail "A: scontrol requeue of the running shard 1"
  echo "ok   A: shard 1 killed mid-run and requeued"
  # A requeued job waits out a begin time; release it now.
  sleep 1
  scontrol update JobId="${shards}_1" StartTime=now 2> /dev/null || true
else
  fail "A: shard 1 never started"
fi
wait_gone "$shards" "$merge" || fail "A: the chain did not finish"
[ "$(state "$merge")" = COMPLETED ] || fail "A: merge job $merge ended $(state "$merge"); $(tail -n 3 "$a/slurm/merge.out")"
grep -q "restart 1" "$a/slurm/shard-1.out" || fail "A: shard 1 was not run again after its requeue"
if dump "$a.db" | cmp -s - "$work/unsharded.dump"; then
  echo "ok   A: the merged database equals the unsharded one"
else
  fail "A: the merged database differs from the unsharded one"
fi

# --- B: a shard cancelled by scancel mid-run, then resubmitted with --resume ---
b=$work/run_b
jobs=$("$submit" --database "$b.db" --image_path "$work/images" --shard_dir "$b" --shards 3 \
  --cpus 1 --merge_mem_mb 512 --tool "$tool" -- "${opts[@]}") || { fail "B: submission"; exit 1; }
echo "$jobs" | sed 's/^/     B: /'
shards=$(job_of "$jobs" shards) merge=$(job_of "$jobs" merge)
if wait_tmp "$b" 2; then
  scancel "${shards}_2" || fail "B: scancel of the running shard 2"
else
  fail "B: shard 2 never started"
fi
wait_gone "$shards" "$merge" || fail "B: the chain did not end"
[ ! -e "$b/shard-00002.matches" ] || fail "B: the cancelled shard left results"
[ "$(state "$merge")" != COMPLETED ] || fail "B: the merge ran without shard 2"
[ "$(sqlite3 "$b.db" 'SELECT count(*) FROM matches')" -eq 0 ] || fail "B: matches written without shard 2"
echo "ok   B: shard 2 cancelled mid-run; the merge was cancelled with it ($(state "$merge"))"
jobs=$("$submit" --resume --shard_dir "$b") || { fail "B: --resume"; exit 1; }
echo "$jobs" | sed 's/^/     B resumed: /'
shards=$(job_of "$jobs" shards) merge=$(job_of "$jobs" merge)
[ "$(squeue -h -j "$shards" -r -o %K 2> /dev/null | sort -u | tr '\n' ' ')" = "2 " ] ||
  [ -e "$b/shard-00002.matches" ] || fail "B: --resume did not submit shard 2 alone"
wait_gone "$shards" "$merge" || fail "B: the resumed chain did not finish"
[ "$(state "$merge")" = COMPLETED ] || fail "B: resumed merge ended $(state "$merge")"
if dump "$b.db" | cmp -s - "$work/unsharded.dump"; then
  echo "ok   B: the database merged after --resume equals the unsharded one"
else
  fail "B: the resumed database differs from the unsharded one"
fi

# --- C: loflat_reconstruct --slurm submits the same chain, with the mapper ---
c=$work/run_c
jobs=$("$build/bin/loflat_reconstruct" --image_path "$work/images" --workspace "$c" --slurm 2 \
  --threads 1 --config loflat-s --resize 320 --pairs exhaustive --slurm_mapper mapper \
  --slurm_merge_mem_mb 1024 --match_tool "$tool" 2> "$work/reconstruct.log") ||
  { tail "$work/reconstruct.log"; fail "C: loflat_reconstruct --slurm"; }
echo "$jobs" | sed 's/^/     C: /'
shards=$(job_of "$jobs" shards) merge=$(job_of "$jobs" merge) mapper=$(job_of "$jobs" mapper)
if [ -n "$mapper" ]; then
  wait_gone "$shards" "$merge" "$mapper" || fail "C: the chain did not finish"
  [ "$(state "$mapper")" = COMPLETED ] || fail "C: mapper job ended $(state "$mapper"); $(tail -n 3 "$c/loflat/shards/slurm/mapper.out")"
  if dump "$c/loflat/database.db" | cmp -s - "$work/unsharded.dump"; then
    echo "ok   C: loflat_reconstruct --slurm: the database equals the unsharded one"
  else
    fail "C: the database of loflat_reconstruct --slurm differs from the unsharded one"
  fi
  [ -f "$c/loflat/sparse/0/images.bin" ] && echo "ok   C: colmap mapper made $c/loflat/sparse/0" ||
    fail "C: no model in $c/loflat/sparse/0"
fi

[ "$failures" -eq 0 ] || { echo "$failures failure(s); logs in $work/log and $work/run_*/slurm"; exit 1; }
echo "all Slurm checks passed"
