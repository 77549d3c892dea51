#!/usr/bin/env bash
# colmap_match_mapper.sh SCENE BUILD_DIR WORKDIR [SHARED_DIR]: loflat_colmap_match with the
# shipped default weights, then the real `colmap mapper`; passes if every image is registered in
# one model. SCENE is `synthetic` (a scene rendered by loflat_render_scene) or `fountain`
# (../shared/data/scenes/fountain-P11, a long test: only with LOFLAT_LONG_TESTS=1).
# Exit 77 (skip) when a prerequisite is missing.
set -euo pipefail
scene=$1 build=$2 work=$3 shared=${4:-}
root=$(cd "$(dirname "$0")/.." && pwd)
command -v colmap > /dev/null || { echo "skip: colmap is not installed"; exit 77; }
if [ -z "${LOFLAT_WEIGHTS:-}" ] && [ ! -s "$root/models/DEFAULT" ]; then
  echo "skip: no shipped default weights (models/DEFAULT) and no LOFLAT_WEIGHTS"; exit 77
fi
weights=()
[ -n "${LOFLAT_WEIGHTS:-}" ] && weights=(--weights "$LOFLAT_WEIGHTS")
rm -rf "$work" && mkdir -p "$work/sparse"
case "$scene" in
  synthetic)
    "$build/bin/loflat_render_scene" "$work/scene" --views 8 --size 640x480 --seed 5
    images=$work/scene/images expected=8 resize=640 ;;
  fountain)
    [ "${LOFLAT_LONG_TESTS:-0}" = 1 ] || { echo "skip: long test (set LOFLAT_LONG_TESTS=1)"; exit 77; }
    images=$shared/data/scenes/fountain-P11/images
    [ -d "$images" ] || { echo "skip: $images is absent"; exit 77; }
    expected=11 resize=840 ;;
  *) echo "unknown scene '$scene'"; exit 2 ;;
esac
start=$(date +%s)
"$build/bin/loflat_colmap_match" "$work/database.db" --image_path "$images" \
    --resize "$resize" "${weights[@]}"
matched=$(date +%s)
colmap mapper --database_path "$work/database.db" --image_path "$images" \
    --output_path "$work/sparse" --Mapper.num_threads 2 \
    --Mapper.tri_ignore_two_view_tracks 0 > "$work/mapper.log" 2>&1 ||
  { tail -20 "$work/mapper.log"; echo "colmap mapper failed"; exit 1; }
mapped=$(date +%s)
best=0
for model in "$work"/sparse/*/; do
  stats=$(colmap model_analyzer --path "$model" 2>&1)
  registered=$(sed -n 's/.*Registered images: *\([0-9]*\).*/\1/p' <<<"$stats" | head -1)
  echo "$model: $(grep -E 'Registered|Points|Mean track|Mean reprojection' <<<"$stats" | tr '\n' ' ')"
  [ "${registered:-0}" -gt "$best" ] && best=$registered
done
echo "matching $((matched - start)) s, mapper $((mapped - matched)) s"
[ "$best" -eq "$expected" ] || { echo "registered $best of $expected images"; exit 1; }
echo "ok: all $expected images registered"
