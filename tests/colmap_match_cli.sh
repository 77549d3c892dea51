#!/usr/bin/env bash
# colmap_match_cli.sh LOFLAT_COLMAP_MATCH WORKDIR: bad input to loflat_colmap_match gets a clear
# message naming the fault, a non-zero exit, and leaves existing files byte for byte unchanged.
set -u
tool=$1 work=$2
rm -rf "$work" && mkdir -p "$work/images" "$work/empty_dir"
# Two small decodable images and fixtures for the failures.
printf 'P5\n64 48\n255\n' > "$work/images/a.pgm" && head -c 3072 /dev/urandom >> "$work/images/a.pgm"
printf 'P5\n64 48\n255\n' > "$work/images/b.pgm" && head -c 3072 /dev/urandom >> "$work/images/b.pgm"
echo "just text, not a database" > "$work/notes.db"
mkdir -p "$work/zero" && cp "$work/images/a.pgm" "$work/zero/" && : > "$work/zero/z.png"
mkdir -p "$work/corrupt" && cp "$work/images/a.pgm" "$work/corrupt/" && echo garbage > "$work/corrupt/c.jpg"
failures=0
check() {  # check NAME CODE REGEX ARGS...
  local name=$1 code=$2 regex=$3
  shift 3
  local output status
  output=$("$tool" "$@" 2>&1)
  status=$?
  if [ "$status" -ne "$code" ] || ! grep -Eq -- "$regex" <<<"$output"; then
    printf 'FAIL %s: exit %s (expected %s), output:\n%s\n' "$name" "$status" "$code" "$output"
    failures=$((failures + 1))
  else
    echo "ok   $name"
  fi
}
before=$(sha256sum "$work/notes.db")
check not_a_database 1 "notes.db.*is not a SQLite database" "$work/notes.db" --image_path "$work/images"
[ "$(sha256sum "$work/notes.db")" = "$before" ] || { echo "FAIL notes.db was modified"; failures=$((failures + 1)); }
check missing_image_dir 1 "no_such_dir.*does not exist" "$work/x.db" --image_path "$work/no_such_dir"
check no_images 1 "empty_dir" "$work/x.db" --image_path "$work/empty_dir"
check zero_size_image 1 "z.png" "$work/z.db" --image_path "$work/zero"
check corrupt_image 1 "c.jpg" "$work/c.db" --image_path "$work/corrupt"
check bad_pairs 2 "pairs" "$work/x.db" --image_path "$work/images" --pairs sequential:0
check unknown_pairs 2 "pairs" "$work/x.db" --image_path "$work/images" --pairs nearest
check missing_pair_file 1 "no_such_list.txt" "$work/p.db" --image_path "$work/images" --pairs "file:$work/no_such_list.txt"
check bad_camera_model 2 "camera_model.*PINHOLE" "$work/x.db" --image_path "$work/images" --camera_model PINHOLEX
check bad_verify 2 "verify must be builtin or colmap" "$work/x.db" --image_path "$work/images" --verify ransac
check absurd_resize 2 "resize" "$work/x.db" --image_path "$work/images" --resize 4
check absurd_cell 2 "cell" "$work/x.db" --image_path "$work/images" --cell -3
check missing_weights 1 "no_such.safetensors.*does not exist" "$work/x.db" --image_path "$work/images" --weights "$work/no_such.safetensors"
check no_image_path 2 "image_path is required" "$work/x.db"
check two_databases 2 "expected one database" "$work/x.db" "$work/y.db" --image_path "$work/images"
check unknown_option 2 "unknown option --colour" "$work/x.db" --image_path "$work/images" --colour
check help 0 "usage: loflat_colmap_match" --help
# Usage errors and missing inputs are found before any database is created.
[ ! -e "$work/x.db" ] || { echo "FAIL x.db was created by a failed run"; failures=$((failures + 1)); }
# Failed runs created no half-made database where none existed.
for db in z.db c.db; do
  if [ -e "$work/$db" ] && [ "$(sqlite3 "$work/$db" 'SELECT count(*) FROM images' 2>/dev/null)" != "0" ]; then
    echo "FAIL $db holds images after a failed registration"; failures=$((failures + 1))
  fi
done
[ "$failures" -eq 0 ] || { echo "$failures failure(s)"; exit 1; }
