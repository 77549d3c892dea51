#!/usr/bin/env bash
# sharded_match_equality.sh LOFLAT_COLMAP_MATCH WORKDIR SHARED_DIR: sharded matching with the real
# matcher (loflat-s, shipped weights) on six kermit photos. The database merged from 1, 2 and 3
# shards, run in different orders, must equal the unsharded run's table for table (cameras,
# images, keypoints, matches, two-view geometries and the resume tables); a shard killed mid-run
# leaves no results and its rerun completes the plan; a merge killed mid-run resumes to the same
# database; mismatched options are refused. Exits 77 (skipped) without ../shared/data or weights.
set -u
tool=$1 work=$2 shared=$3
root=$(cd "$(dirname "$0")/.." && pwd)
photos=$shared/data/scenes/kermit/images
[ -d "$photos" ] || { echo "skipped: no $photos"; exit 77; }
[ -s "$root/models/DEFAULT" ] || { echo "skipped: no shipped weights (models/DEFAULT)"; exit 77; }
command -v sqlite3 > /dev/null || { echo "skipped: no sqlite3"; exit 77; }
rm -rf "$work" && mkdir -p "$work/images"
for i in 0 1 2 3 4 5; do cp "$photos/kermit00$i.jpg" "$work/images/"; done
opts=(--config loflat-s --resize 320 --threads 1 --pairs exhaustive --batch_pairs 2)
failures=0
fail() { echo "FAIL $*"; failures=$((failures + 1)); }

# Every table a run writes, row by row, as text.
dump() {
  for table in cameras images keypoints descriptors matches two_view_geometries loflat_pairs \
               loflat_keypoint_cells loflat_settings; do
    echo "== $table"
    sqlite3 -quote "$1" "SELECT * FROM $table ORDER BY 1, 2" | md5sum
    sqlite3 "$1" "SELECT count(*) FROM $table"
  done
}

nice -n 5 "$tool" "$work/unsharded.db" --image_path "$work/images" "${opts[@]}" \
  > "$work/unsharded.log" 2>&1 || { tail "$work/unsharded.log"; echo "FAIL unsharded run"; exit 1; }
dump "$work/unsharded.db" > "$work/unsharded.dump"
[ "$(sqlite3 "$work/unsharded.db" 'SELECT count(*) FROM two_view_geometries WHERE rows > 0')" -ge 10 ] ||
  fail "the unsharded run verified too few pairs to compare"

# sharded N ORDER...: plan, the shards in ORDER, merge; the database must equal the unsharded one.
sharded() {
  local n=$1 tag="n$1_$2" k
  shift
  local dir=$work/$tag
  nice -n 5 "$tool" "$dir.db" --image_path "$work/images" "${opts[@]}" --plan "$dir" \
    --shards "$n" > "$dir.log" 2>&1 || { tail "$dir.log"; fail "$tag: plan"; return; }
  for k in "$@"; do
    nice -n 5 "$tool" --plan "$dir" --shard "$k" >> "$dir.log" 2>&1 || { tail "$dir.log"; fail "$tag: shard $k"; return; }
  done
  nice -n 5 "$tool" --merge "$dir" >> "$dir.log" 2>&1 || { tail "$dir.log"; fail "$tag: merge"; return; }
  if dump "$dir.db" | cmp -s - "$work/unsharded.dump"; then
    echo "ok   $n shard(s) in the order $*: the database equals the unsharded one"
  else
    fail "$tag: the merged database differs from the unsharded one"
    dump "$dir.db" | diff - "$work/unsharded.dump" | head
  fi
}
sharded 1 0
sharded 2 1 0
sharded 3 2 0 1
sharded 3 1 2 0

# A shard killed mid-run: no results under its name; the rerun redoes it, the kept shards stay.
dir=$work/killed
nice -n 5 "$tool" "$dir.db" --image_path "$work/images" "${opts[@]}" --plan "$dir" --shards 2 \
  > "$dir.log" 2>&1 || fail "killed: plan"
nice -n 5 "$tool" --plan "$dir" --shard 0 >> "$dir.log" 2>&1 || fail "killed: shard 0"
before=$(stat -c %Y.%s "$dir/shard-00000.matches")
nice -n 5 "$tool" --plan "$dir" --shard 1 >> "$dir.log" 2>&1 &
pid=$!
for _ in $(seq 1 200); do [ -e "$dir/shard-00001.matches.tmp" ] && break; sleep 0.05; done
kill -9 "$pid" 2> /dev/null
wait "$pid" 2> /dev/null
[ ! -e "$dir/shard-00001.matches" ] || fail "killed: shard 1 left results after kill -9"
nice -n 5 "$tool" --merge "$dir" > "$dir.merge.log" 2>&1
[ $? -eq 1 ] && grep -q "shard(s) .* have no results yet (1)" "$dir.merge.log" ||
  { cat "$dir.merge.log"; fail "killed: the merge did not refuse the missing shard 1"; }
[ "$(sqlite3 "$dir.db" 'SELECT count(*) FROM matches')" -eq 0 ] || fail "killed: refused merge wrote"
for k in 0 1; do nice -n 5 "$tool" --plan "$dir" --shard "$k" >> "$dir.log" 2>&1 || fail "killed: rerun $k"; done
grep -q "shard 0 | already done" "$dir.log" || fail "killed: the rerun of shard 0 matched it again"
[ "$(stat -c %Y.%s "$dir/shard-00000.matches")" = "$before" ] || fail "killed: shard 0 was rewritten"

# A merge killed mid-run (after some batches): the rerun resumes to the same database.
nice -n 5 "$tool" --merge "$dir" > "$dir.merge.log" 2>&1 &
pid=$!
for _ in $(seq 1 400); do
  [ "$(sqlite3 "$dir.db" 'SELECT count(*) FROM loflat_pairs' 2> /dev/null || echo 0)" -ge 2 ] && break
  sleep 0.02
done
kill -9 "$pid" 2> /dev/null
wait "$pid" 2> /dev/null
nice -n 5 "$tool" --merge "$dir" >> "$dir.merge.log" 2>&1 || { tail "$dir.merge.log"; fail "killed: merge rerun"; }
if dump "$dir.db" | cmp -s - "$work/unsharded.dump"; then
  echo "ok   a shard and a merge killed mid-run: the reruns give the unsharded database"
else
  fail "killed: the resumed database differs from the unsharded one"
fi

# Shards and merges take the plan's options; other ones are refused (exit 2), nothing written.
out=$("$tool" --plan "$dir" --shard 0 --resize 640 2>&1)
[ $? -eq 2 ] && grep -q "differs from the plan" <<<"$out" || fail "other --resize accepted: $out"
out=$("$tool" --plan "$dir" --shard 7 2>&1)
[ $? -eq 1 ] && grep -q "has shards 0 to 1" <<<"$out" || fail "shard 7 accepted: $out"
out=$("$tool" "$work/x.db" --image_path "$work/images" --shards 2 2>&1)
[ $? -eq 2 ] && grep -q -- "--shards needs --plan" <<<"$out" || fail "--shards without --plan: $out"
out=$("$tool" "$work/x.db" --image_path "$work/images" "${opts[@]}" --resize 640 --plan "$dir" \
  --shards 2 2>&1)
[ $? -eq 1 ] && grep -q "holds the plan of another run" <<<"$out" && [ ! -e "$work/x.db" ] ||
  fail "a second plan into a planned folder: $out"
out=$("$tool" --merge "$work/nowhere" 2>&1)
[ $? -eq 1 ] && grep -q "has no plan" <<<"$out" || fail "missing plan: $out"

[ "$failures" -eq 0 ] || { echo "$failures failure(s)"; exit 1; }
echo "all sharded matching checks passed"
