#!/usr/bin/env bash
# newer_colmap_e2e.sh BUILD_DIR WORKDIR SHARED_DIR: loflat_colmap_match with a COLMAP newer than
# Debian's 3.8, the binary that LOFLAT_COLMAP_NEW names (scripts/build_colmap.sh builds one), on
# six templeRing views (640x480) with the loflat-s preset:
#   1. a database made by that COLMAP's feature_extractor is matched with --overwrite, and that
#      COLMAP's mapper registers every image;
#   2. a database that loflat_colmap_match creates at that COLMAP's version is accepted by its
#      mapper, which registers every image;
#   3. that COLMAP's database_merger merges two of our databases (halves of the views), which
#      loflat_colmap_match then accepts and completes, and the mapper registers every image.
# Exits 77 (skipped) without LOFLAT_COLMAP_NEW, the scene or the shipped weights.
set -uo pipefail
build=$1 work=$2 shared=$3
root=$(cd "$(dirname "$0")/.." && pwd)
new=${LOFLAT_COLMAP_NEW:-}
if [ -z "$new" ]; then
  echo "skipped: LOFLAT_COLMAP_NEW is not set (scripts/build_colmap.sh 3.13.0 PREFIX builds a"
  echo "newer COLMAP; set LOFLAT_COLMAP_NEW=PREFIX/bin/colmap)"
  exit 77
fi
[ -x "$new" ] || { echo "skipped: LOFLAT_COLMAP_NEW '$new' is not an executable"; exit 77; }
scene=$shared/data/scenes/templeRing
[ -d "$scene" ] || { echo "skipped: $scene is absent"; exit 77; }
if [ -z "${LOFLAT_WEIGHTS:-}" ] && [ ! -s "$root/models/DEFAULT" ]; then
  echo "skipped: no shipped default weights (models/DEFAULT) and no LOFLAT_WEIGHTS"; exit 77
fi
weights=()
[ -n "${LOFLAT_WEIGHTS:-}" ] && weights=(--weights "$LOFLAT_WEIGHTS")
tool=$build/bin/loflat_colmap_match
version_line=$("$new" help 2>&1 | head -n 1)
release=$(sed -n 's/^COLMAP \([0-9]*\.[0-9]*\(\.[0-9]*\)\{0,1\}\).*/\1/p' <<<"$version_line")
[ -n "$release" ] || { echo "FAIL: '$new help' printed no version: $version_line"; exit 1; }
echo "newer COLMAP: $version_line"
# The option names of the release (3.13 renamed SiftExtraction.* to FeatureExtraction.*).
if "$new" feature_extractor -h 2>&1 | grep -q -- "--FeatureExtraction.use_gpu"; then
  extraction=FeatureExtraction
else
  extraction=SiftExtraction
fi

rm -rf "$work" && mkdir -p "$work/imgs" "$work/part1" "$work/part2"
views=(templeR0013 templeR0014 templeR0015 templeR0016 templeR0017 templeR0018)
for i in "${!views[@]}"; do
  cp "$scene/${views[$i]}.png" "$work/imgs/"
  if [ "$i" -lt 3 ]; then cp "$scene/${views[$i]}.png" "$work/part1/"; else
    cp "$scene/${views[$i]}.png" "$work/part2/"; fi
done
expected=${#views[@]}
fast=(--config loflat-s --resize 640 --threads 2 "${weights[@]}")
failures=0
fail() { echo "FAIL $*"; failures=$((failures + 1)); }
count() { sqlite3 "$1" "$2"; }

# match NAME ARGS...: loflat_colmap_match, its log in WORK/NAME.log.
match() {
  local name=$1
  shift
  nice -n 5 "$tool" "$@" "${fast[@]}" > "$work/$name.log" 2>&1 ||
    { fail "$name: loflat_colmap_match failed:"; tail -n 15 "$work/$name.log"; return 1; }
  tail -n 2 "$work/$name.log"
}

# mapped NAME DB: the newer COLMAP's mapper registers every image in one model.
mapped() {
  local name=$1 db=$2 sparse=$work/sparse_$1 best=0 model stats registered
  mkdir -p "$sparse"
  nice -n 5 "$new" mapper --database_path "$db" --image_path "$work/imgs" --output_path "$sparse" \
      --Mapper.num_threads 2 --Mapper.tri_ignore_two_view_tracks 0 > "$work/$name.mapper.log" 2>&1 ||
    { fail "$name: mapper failed:"; tail -n 15 "$work/$name.mapper.log"; return 1; }
  for model in "$sparse"/*/; do
    [ -d "$model" ] || continue
    stats=$("$new" model_analyzer --path "$model" 2>&1)
    registered=$(sed -n 's/.*Registered images: *\([0-9]*\).*/\1/p' <<<"$stats" | head -n 1)
    [ "${registered:-0}" -gt "$best" ] && best=$registered
  done
  if [ "$best" -ne "$expected" ]; then
    fail "$name: the mapper of COLMAP $release registered $best of $expected images"
    tail -n 5 "$work/$name.mapper.log"
    return 1
  fi
  echo "ok   $name: COLMAP $release's mapper registered all $expected images"
}

# frames_complete NAME DB: with rig/frame tables, every image is the data of a frame.
frames_complete() {
  if [ "$(count "$2" "SELECT count(*) FROM sqlite_master WHERE name = 'frames'")" = 1 ]; then
    local lacking
    lacking=$(count "$2" "SELECT count(*) FROM images WHERE image_id NOT IN (SELECT data_id FROM
      frame_data WHERE sensor_type = 0)")
    [ "$lacking" = 0 ] || fail "$1: $lacking image(s) without a frame"
  fi
}

# same_schema NAME THEIRS OURS: the COLMAP tables and indices of two databases are the same
# (whitespace aside), and so is user_version; tables of this tool (loflat_*) are left out.
same_schema() {
  python3 - "$2" "$3" <<'PY' || { fail "$1: the schemas differ"; return 1; }
import re, sqlite3, sys
def schema(path):
    db = sqlite3.connect(path)
    rows = db.execute("SELECT type, name, sql FROM sqlite_master WHERE tbl_name NOT LIKE 'loflat_%' "
                      "ORDER BY name").fetchall()
    norm = lambda s: re.sub(r" ?([(),]) ?", r"\1", re.sub(r"\s+", " ", s or "")).strip()
    return [(t, n, norm(s)) for t, n, s in rows], db.execute("PRAGMA user_version").fetchone()[0]
theirs, ours = schema(sys.argv[1]), schema(sys.argv[2])
if theirs != ours:
    for a, b in zip(theirs[0], ours[0]):
        if a != b: print("theirs:", a, "\nours:  ", b)
    print("names:", [r[1] for r in theirs[0]], [r[1] for r in ours[0]], theirs[1], ours[1])
    sys.exit(1)
PY
}

# --- 1. feature_extractor's database, matched with --overwrite ---
# --- 1. feature_extractor's database, matched with --overwrite ---
db=$work/extracted.db
nice -n 5 "$new" feature_extractor --database_path "$db" --image_path "$work/imgs" \
    --"$extraction".use_gpu 0 --"$extraction".num_threads 2 > "$work/extractor.log" 2>&1 ||
  { fail "feature_extractor failed:"; tail -n 15 "$work/extractor.log"; }
echo "feature_extractor: $(count "$db" 'SELECT count(*) FROM images') images," \
     "tables $(count "$db" "SELECT group_concat(name, ' ') FROM sqlite_master WHERE type = 'table'")"
if match overwrite_extracted "$db" --image_path "$work/imgs" --overwrite; then
  frames_complete overwrite_extracted "$db"
  mapped overwrite_extracted "$db"
fi

# --- 2. a database we create at this COLMAP's version ---
db=$work/ours.db
if match created "$db" --image_path "$work/imgs" --colmap_version "$release"; then
  grep "new database" "$work/created.log"
  "$new" database_creator --database_path "$work/creator.db" > "$work/creator.log" 2>&1 ||
    fail "database_creator failed"
  same_schema created_schema "$work/creator.db" "$db" &&
    echo "ok   created_schema: the tables of COLMAP $release's database_creator"
  frames_complete created "$db"
  mapped created "$db"
fi

# --- 3. database_merger of two of our databases ---
match part1 "$work/part1.db" --image_path "$work/part1" --colmap_version "$release"
match part2 "$work/part2.db" --image_path "$work/part2" --colmap_version "$release"
merged=$work/merged.db
if nice -n 5 "$new" database_merger --database_path1 "$work/part1.db" \
    --database_path2 "$work/part2.db" --merged_database_path "$merged" > "$work/merger.log" 2>&1; then
  images=$(count "$merged" 'SELECT count(*) FROM images')
  pairs=$(count "$merged" 'SELECT count(*) FROM two_view_geometries')
  parts=$(( $(count "$work/part1.db" 'SELECT count(*) FROM two_view_geometries') +
            $(count "$work/part2.db" 'SELECT count(*) FROM two_view_geometries') ))
  if [ "$images" != "$expected" ] || [ "$pairs" != "$parts" ]; then
    fail "database_merger: $images images, $pairs geometries (expected $expected, $parts)"
  else
    echo "ok   database_merger: $images images, $pairs verified pairs of the two halves"
  fi
  frames_complete database_merger "$merged"
  # COLMAP 3.12-3.13's merger leaves the frames of the second database in rigs of the first
  # database's cameras (fixed in 4.0), on which their mapper aborts: without --overwrite the run
  # is refused naming them, and the database is left as it is.
  misplaced=$(count "$merged" "SELECT count(*) FROM frames f JOIN frame_data d USING (frame_id)
    WHERE NOT EXISTS (SELECT 1 FROM rigs r WHERE r.rig_id = f.rig_id AND r.ref_sensor_id =
    d.sensor_id) AND NOT EXISTS (SELECT 1 FROM rig_sensors s WHERE s.rig_id = f.rig_id AND
    s.sensor_id = d.sensor_id)" 2>/dev/null || echo 0)
  echo "database_merger: $misplaced frame(s) in a rig without their camera"
  if [ "$misplaced" -gt 0 ]; then
    cp "$merged" "$merged.orig"
    nice -n 5 "$tool" "$merged" --image_path "$work/imgs" "${fast[@]}" > "$work/merged_refused.log" 2>&1
    status=$?
    if [ "$status" -ne 1 ] || ! grep -q "does not hold camera" "$work/merged_refused.log"; then
      fail "merged_refused: exit $status"; tail -n 5 "$work/merged_refused.log"
    elif ! cmp -s "$merged" "$merged.orig"; then
      fail "merged_refused: the refused run changed $merged"
    else
      echo "ok   merged_refused: the misplaced frames are named, nothing was changed"
    fi
  fi
  # The merged database lacks our side tables: its rows are rewritten with --overwrite (which
  # also puts the frames into their cameras' rigs), and the pairs across the halves are matched.
  if match merged_completed "$merged" --image_path "$work/imgs" --overwrite; then
    grep -o "[0-9]* frame(s) put into their camera's rig" "$work/merged_completed.log" || true
    mapped merged_completed "$merged"
  fi
else
  fail "database_merger failed:"; tail -n 15 "$work/merger.log"
fi

[ "$failures" -eq 0 ] || { echo "$failures failure(s)"; exit 1; }
echo "all newer COLMAP ($version_line) cases passed"
