#!/usr/bin/env bash
# colmap_match_robustness.sh LOFLAT_COLMAP_MATCH LOFLAT_MATCH LOFLAT_EVAL_PAIRS WORKDIR SHARED_DIR:
# bad input and hostile conditions, built from real photos: folder link loops, a truncated JPEG,
# an absurd --resize and the memory budget, refused pair lists, too small images, damaged rows of
# a database, two runs on one database, a held lock, kill -9 during `--verify colmap`. Each
# refusal must exit with the code the README gives, name the culprit, and leave an existing
# database byte for byte unchanged (or create none). Exits 77 (skipped) without ../shared/data.
set -u
tool=$1 match=$2 eval_pairs=$3 work=$4 shared=$5
photos=$shared/data/scenes/kermit/images
[ -d "$photos" ] || { echo "skipped: no $photos"; exit 77; }
rm -rf "$work" && mkdir -p "$work/imgs"
cp "$photos/kermit000.jpg" "$work/imgs/a.jpg"
cp "$photos/kermit001.jpg" "$work/imgs/b.jpg"
cp "$photos/kermit002.jpg" "$work/imgs/c.jpg"
fast=(--resize 320 --threads 2)
failures=0
fail() { echo "FAIL $*"; failures=$((failures + 1)); }

# run NAME CODE REGEX ARGS...: runs the tool, checks its exit code and that its output matches.
run() {
  local name=$1 code=$2 regex=$3
  shift 3
  local status
  output=$(nice -n 5 "$tool" "$@" "${fast[@]}" 2>&1)
  status=$?
  if [ "$status" -ne "$code" ] || ! grep -Eq -- "$regex" <<<"$output"; then
    fail "$name: exit $status (expected $code, /$regex/), output:"
    printf '%s\n' "$output" | tail -n 15
    return 1
  fi
  echo "ok   $name"
}
# unchanged NAME DB: the database is byte-identical to its copy DB.orig.
unchanged() { cmp -s "$2" "$2.orig" || fail "$1: $2 was modified"; }
# absent NAME DB: no database (nor its WAL files) was created.
absent() { for f in "$2" "$2-wal" "$2-shm"; do [ ! -e "$f" ] || fail "$1: $f was created"; done; }
# fresh DB: a copy of the finished good database, and its reference copy DB.orig.
fresh() { cp "$work/good.db" "$1" && cp "$work/good.db" "$1.orig"; }
count() { sqlite3 "$1" "$2"; }

# --- a finished database to start from ---
run good_run 0 "pairs 3 " "$work/good.db" --image_path "$work/imgs" || exit 1

# --- 1. folder links are not followed; loops neither hang nor repeat images ---
mkdir -p "$work/loops/sub"
cp "$work/imgs/"*.jpg "$work/loops/"
ln -s .. "$work/loops/sub/up"
ln -s . "$work/loops/loop"
ln -s "$work/loops" "$work/loops/self"
ln -s "$photos/kermit003.jpg" "$work/loops/d.jpg"  # a link to a file is an image
output=$(timeout 120 nice -n 5 "$tool" "$work/loops.db" --image_path "$work/loops" "${fast[@]}" \
           --pairs sequential:1 2>&1)
status=$?
if [ "$status" -ne 0 ] || ! grep -q "skipped 3 symbolic link(s) to folders" <<<"$output"; then
  fail "symlink_loops: exit $status"; printf '%s\n' "$output" | tail -n 8
elif [ "$(count "$work/loops.db" 'SELECT count(*) FROM images')" != 4 ]; then
  fail "symlink_loops: $(count "$work/loops.db" 'SELECT group_concat(name) FROM images')"
else
  echo "ok   symlink_loops (4 images, 3 folder links skipped)"
fi

# --- 2. a truncated JPEG is refused by name, in both tools ---
mkdir -p "$work/cut"
cp "$work/imgs/"*.jpg "$work/cut/"
head -c 3072 "$photos/kermit003.jpg" > "$work/cut/cut.jpg"
run truncated_jpeg_new_db 1 "cut.jpg.*JPEG data is truncated" "$work/cut.db" --image_path "$work/cut"
absent truncated_jpeg_new_db "$work/cut.db"
fresh "$work/cut_existing.db"
run truncated_jpeg_existing_db 1 "cut.jpg.*truncated" "$work/cut_existing.db" --image_path "$work/cut"
unchanged truncated_jpeg_existing_db "$work/cut_existing.db"
output=$(nice -n 5 "$match" "$work/cut/a.jpg" "$work/cut/cut.jpg" --resize 320 2>&1)
status=$?
if [ "$status" -ne 1 ] || ! grep -q "cut.jpg.*truncated" <<<"$output"; then
  fail "truncated_jpeg_loflat_match: exit $status: $output"
else
  echo "ok   truncated_jpeg_loflat_match"
fi

# --- 3. --resize is bounded to 2x an image's size; the memory estimate refuses over budget ---
output=$(nice -n 5 "$tool" "$work/big.db" --image_path "$work/imgs" --resize 8192 --threads 2 \
           --max_memory_mb 400 2>&1)
status=$?
if [ "$status" -ne 1 ] || ! grep -q "at most 2x" <<<"$output" ||
   ! grep -Eq "image '[abc].jpg' at 1280x960 would need about .* over the budget of 400 MiB.*--resize [0-9]+ would fit" <<<"$output"; then
  fail "absurd_resize: exit $status"; printf '%s\n' "$output" | tail -n 5
else
  echo "ok   absurd_resize ($(grep -o -- '--resize [0-9]* would fit' <<<"$output"))"
fi
absent absurd_resize "$work/big.db"
fits=$(grep -o -- '--resize [0-9]* would fit' <<<"$output" | grep -o '[0-9]*')
if [ -n "$fits" ]; then
  # The suggested --resize itself, not the fast default run() appends.
  saved_fast=("${fast[@]}")
  fast=(--threads 2)
  run resize_that_fits_is_accepted 0 "pairs 3 " "$work/fits.db" --image_path "$work/imgs" \
      --max_memory_mb 400 --resize "$fits"
  fast=("${saved_fast[@]}")
fi
output=$(nice -n 5 "$match" "$work/imgs/a.jpg" "$work/imgs/b.jpg" --resize 1600 --max_memory_mb 500 2>&1)
status=$?
if [ "$status" -ne 1 ] || ! grep -Eq "a.jpg' at 1600x1200 would need .*--resize [0-9]+ would fit" <<<"$output"; then
  fail "loflat_match_budget: exit $status: $output"
else
  echo "ok   loflat_match_budget"
fi

graf=$shared/data/homography/graf
if [ -d "$graf" ]; then
  output=$(nice -n 5 "$eval_pairs" --homography "$graf" --matcher loflat --resize 640 --threads 2 \
             --max_pairs 1 --max_memory_mb 400 2>&1)
  status=$?
  if [ "$status" -ne 1 ] || ! grep -Eq "img[12].png' would need about .* over the budget of 400 MiB .*--resize [0-9]+ would fit" <<<"$output"; then
    fail "eval_pairs_budget: exit $status: $(tail -n 2 <<<"$output")"
  else
    echo "ok   eval_pairs_budget"
  fi
fi

# --- 4. refusals before anything is written: new databases absent, existing ones unchanged ---
printf 'a.jpg nosuch.jpg\n' > "$work/unknown.txt"
printf 'a.jpg b.jpg\nb.jpg b.jpg\n' > "$work/twice.txt"
mkdir -p "$work/thin" "$work/dot"
cp "$work/imgs/"*.jpg "$work/thin/" && cp "$work/imgs/"*.jpg "$work/dot/"
{ printf 'P5\n640 1\n255\n'; head -c 640 /dev/urandom; } > "$work/thin/thin.pgm"
{ printf 'P5\n1 1\n255\n'; printf 'x'; } > "$work/dot/dot.pgm"
for db in new existing; do
  target=$work/refused_$db.db
  rm -f "$target" "$target.orig"
  [ "$db" = existing ] && fresh "$target"
  check() { if [ "$db" = existing ]; then unchanged "$1" "$target"; else absent "$1" "$target"; fi; }
  run "pairs_unknown_image_$db" 1 "unknown.txt:1: unknown image 'nosuch.jpg'" "$target" \
      --image_path "$work/imgs" --pairs "file:$work/unknown.txt"
  check "pairs_unknown_image_$db"
  run "pairs_same_image_twice_$db" 1 "twice.txt:2: pair of 'b.jpg' with itself" "$target" \
      --image_path "$work/imgs" --pairs "file:$work/twice.txt"
  check "pairs_same_image_twice_$db"
  run "image_640x1_$db" 1 "too small for the model.*thin.pgm" "$target" --image_path "$work/thin"
  check "image_640x1_$db"
  run "image_1x1_$db" 1 "too small for the model.*dot.pgm" "$target" --image_path "$work/dot"
  check "image_1x1_$db"
  run "camera_params_count_$db" 2 "camera_params: model PINHOLE takes 4" "$target" \
      --image_path "$work/imgs" --camera_model PINHOLE --camera_params 1,2
  check "camera_params_count_$db"
  run "image_path_is_a_file_$db" 1 "a.jpg' is not a directory" "$target" \
      --image_path "$work/imgs/a.jpg"
  check "image_path_is_a_file_$db"
done

# A refused run changes nothing in a database out of WAL mode, of COLMAP < 3.5 (two_view_geometries
# without F/E/H/qvec/tvec) and with a lower user_version: switches and upgrades wait for the first
# write, which a refused run never reaches.
for old in rollback_journal pre_3_5; do
  target=$work/refused_$old.db
  cp "$work/good.db" "$target"
  sqlite3 "$target" "PRAGMA journal_mode = DELETE;" > /dev/null
  if [ "$old" = pre_3_5 ]; then
    sqlite3 "$target" "CREATE TABLE tvg_old AS SELECT pair_id, rows, cols, data, config FROM
      two_view_geometries; DROP TABLE two_view_geometries; CREATE TABLE two_view_geometries
      (pair_id INTEGER PRIMARY KEY NOT NULL, rows INTEGER NOT NULL, cols INTEGER NOT NULL, data
      BLOB, config INTEGER NOT NULL); INSERT INTO two_view_geometries SELECT * FROM tvg_old;
      DROP TABLE tvg_old; PRAGMA user_version = 0; VACUUM;"
  fi
  cp "$target" "$target.orig"
  run "refused_$old" 1 "unknown.txt:1: unknown image 'nosuch.jpg'" "$target" \
      --image_path "$work/imgs" --pairs "file:$work/unknown.txt"
  unchanged "refused_$old" "$target"
  [ ! -e "$target-wal" ] || fail "refused_$old: $target-wal was created"
done

# An image registered earlier and now gone: refused; --overwrite drops it and recovers.
fresh "$work/gone.db"
mkdir -p "$work/two" && cp "$work/imgs/a.jpg" "$work/imgs/b.jpg" "$work/two/"
run missing_listed_image 1 "1 image\(s\) listed .* missing .*'c.jpg'" "$work/gone.db" --image_path "$work/two"
unchanged missing_listed_image "$work/gone.db"
run missing_listed_image_overwrite 0 "1 dropped" "$work/gone.db" --image_path "$work/two" --overwrite
[ "$(count "$work/gone.db" 'SELECT group_concat(name) FROM images')" = "a.jpg,b.jpg" ] ||
  fail "missing_listed_image_overwrite: images $(count "$work/gone.db" 'SELECT group_concat(name) FROM images')"

# An absurd EXIF focal (35 mm equivalent 65535) falls back to the default, with a log line.
mkdir -p "$work/exif"
cp "$work/imgs/b.jpg" "$work/exif/"
/usr/bin/python3 - "$work/imgs/a.jpg" "$work/exif/a.jpg" <<'PY'
import struct, sys
data = open(sys.argv[1], "rb").read()
# TIFF (little-endian): IFD0 with the Exif IFD pointer, Exif IFD with FocalLengthIn35mmFilm.
tiff = b"II*\x00" + struct.pack("<I", 8)
tiff += struct.pack("<H", 1) + struct.pack("<HHII", 0x8769, 4, 1, 26) + struct.pack("<I", 0)
tiff += struct.pack("<H", 1) + struct.pack("<HHIHH", 0xA405, 3, 1, 65535, 0) + struct.pack("<I", 0)
app1 = b"Exif\x00\x00" + tiff
open(sys.argv[2], "wb").write(data[:2] + b"\xff\xe1" + struct.pack(">H", len(app1) + 2) + app1 + data[2:])
PY
run absurd_exif_focal 0 "a.jpg': EXIF focal of 1198 ?[0-9]* px .*using the default" "$work/exif.db" --image_path "$work/exif"
[ "$(count "$work/exif.db" "SELECT prior_focal_length FROM cameras JOIN images USING (camera_id) WHERE name = 'a.jpg'")" = 0 ] ||
  fail "absurd_exif_focal: the camera keeps a focal prior"

# --- 5. damaged rows of a half-written database are refused with the table and the row ---
damage() {  # damage NAME REGEX SQL
  local db=$work/damaged_$1.db
  fresh "$db"
  sqlite3 "$db" "DELETE FROM loflat_pairs WHERE pair_id = (SELECT max(pair_id) FROM loflat_pairs); $3" || fail "$1: sqlite3"
  cp "$db" "$db.orig"
  run "damaged_$1" 1 "$2" "$db" --image_path "$work/imgs" && unchanged "damaged_$1" "$db"
}
damage keypoints_blob "table keypoints, image 1 'a.jpg': rows=[0-9]+ cols=2 but the blob holds 10 bytes" \
  "UPDATE keypoints SET data = zeroblob(10) WHERE image_id = 1"
damage match_index "table matches, pair [0-9]+ .*indexes \(2147483647, " \
  "UPDATE matches SET data = X'FFFFFF7F' || substr(data, 5) WHERE pair_id = (SELECT min(pair_id) FROM matches)"
damage matches_rows "table matches, pair [0-9]+ .*rows=99999 cols=2" \
  "UPDATE matches SET rows = 99999 WHERE pair_id = (SELECT min(pair_id) FROM matches)"
damage camera_id "table images.*'b.jpg'.*camera_id 999" "UPDATE images SET camera_id = 999 WHERE name = 'b.jpg'"
run damaged_camera_id_overwrite 0 "pairs 3 " "$work/damaged_camera_id.db" --image_path "$work/imgs" --overwrite

# --- 6. one writer per database: a second run is refused at once, or waits with --wait ---
slow=(--resize 640 --threads 2)  # the first run must outlast the start of the others
nice -n 5 "$tool" "$work/shared.db" --image_path "$work/imgs" "${slow[@]}" > "$work/first.log" 2>&1 &
first=$!
for _ in $(seq 300); do
  [ -e "$work/shared.db" ] && ! flock -n "$work/shared.db" true 2>/dev/null && break
  sleep 0.1
done
nice -n 5 "$tool" "$work/shared.db" --image_path "$work/imgs" "${slow[@]}" --wait > "$work/waiter.log" 2>&1 &
waiter=$!
start=$(date +%s)
output=$(nice -n 5 "$tool" "$work/shared.db" --image_path "$work/imgs" "${slow[@]}" 2>&1)
status=$?
if [ "$status" -ne 1 ] || ! grep -q "shared.db' is in use: another loflat_colmap_match run holds it" <<<"$output"; then
  fail "second_writer: exit $status: $(tail -n 3 <<<"$output")"
elif [ $(($(date +%s) - start)) -ge 15 ]; then
  fail "second_writer: not refused at once"
else
  echo "ok   second_writer (refused)"
fi
wait "$first" || fail "first_writer: exit $?"
grep -q "pairs 3 (3 matched now" "$work/first.log" || fail "first_writer: $(tail -n 3 "$work/first.log")"
wait "$waiter" || fail "second_writer_waits: exit $?"
if grep -q "waiting for the other run" "$work/waiter.log" &&
   grep -q "pairs 3 (0 matched now, 3 from an earlier run)" "$work/waiter.log"; then
  echo "ok   second_writer_waits (--wait, then resumed with nothing left)"
else
  fail "second_writer_waits: $(tail -n 4 "$work/waiter.log")"
fi

# A lock held by another process (flock), and SQLite's write lock held past --busy_timeout_s.
fresh "$work/held.db"
flock "$work/held.db" sleep 30 &
holder=$!
sleep 0.5
run held_lock 1 "held.db' is in use" "$work/held.db" --image_path "$work/imgs"
unchanged held_lock "$work/held.db"
kill "$holder" 2>/dev/null; wait "$holder" 2>/dev/null
fresh "$work/busy.db"
{ echo "BEGIN IMMEDIATE; DELETE FROM loflat_settings;"; sleep 6; echo "ROLLBACK;"; } | sqlite3 "$work/busy.db" &
writer=$!
sleep 0.5
run sqlite_busy_timeout 1 "busy.db' is locked by another process" "$work/busy.db" --image_path "$work/imgs" --busy_timeout_s 1
wait "$writer"
unchanged sqlite_busy_timeout "$work/busy.db"

# --- 7. kill -9 at several points of a --verify colmap run: no colmap child survives ---
# A `colmap` that waits 2 s in its own process before it execs the real one, so that kills land
# while the child is alive. The first kill lands while matching, the others while verifying a
# finished database whose geometries were deleted (colmap verifies them again).
mkdir -p "$work/bin"
printf '#!/usr/bin/python3\nimport os, sys, time\ntime.sleep(2)\nos.execv("%s", ["colmap"] + sys.argv[1:])\n' \
  "$(command -v colmap)" > "$work/bin/colmap"
chmod +x "$work/bin/colmap"
for delay in matching 0.3 1.5 2.1; do
  db=$work/verify_$delay.db
  rm -f "$db"*
  if [ "$delay" != matching ]; then
    cp "$work/good.db" "$db" && sqlite3 "$db" "DELETE FROM two_view_geometries"
  fi
  PATH=$work/bin:$PATH nice -n 5 "$tool" "$db" --image_path "$work/imgs" "${fast[@]}" --verify colmap \
    --batch_pairs 1 > "$work/verify_$delay.log" 2>&1 &
  pid=$!
  if [ "$delay" = matching ]; then
    for _ in $(seq 300); do grep -q "matching" "$work/verify_$delay.log" && break; sleep 0.05; done
  else
    for _ in $(seq 600); do grep -q "^verification:" "$work/verify_$delay.log" && break; sleep 0.05; done
    sleep "$delay"
  fi
  alive=$(pgrep -f -- "--database_path $db" || true)
  kill -9 "$pid"; wait "$pid" 2>/dev/null
  if [ "$delay" != matching ] && [ -z "$alive" ]; then
    fail "kill_verify_colmap_$delay: no colmap child was running when the run was killed"
  fi
  sleep 0.5
  survivors=$(pgrep -f -- "--database_path $db" || true)
  if [ -n "$survivors" ]; then
    fail "kill_verify_colmap_$delay: child(ren) $survivors outlived the killed run"
    kill -9 $survivors 2>/dev/null
  else
    echo "ok   kill_verify_colmap_$delay (no colmap child left)"
  fi
done
run verify_colmap_resumes 0 "pairs 3 " "$work/verify_matching.db" --image_path "$work/imgs" --verify colmap
[ "$(count "$work/verify_matching.db" 'SELECT count(*) FROM two_view_geometries')" = 3 ] ||
  fail "verify_colmap_resumes: $(count "$work/verify_matching.db" 'SELECT count(*) FROM two_view_geometries') geometries"

[ "$failures" -eq 0 ] || { echo "$failures failure(s)"; exit 1; }
echo "all robustness cases passed"
