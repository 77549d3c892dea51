#!/usr/bin/env bash
# Runs loflat_eval_pairs on every dev benchmark of ../shared/data (LoFLAT and OpenCV SIFT) and
# writes OUT_DIR/<scene>.json plus OUT_DIR/summary.md, a markdown table of the figures.
#   scripts/dev_benchmarks.sh OUT_DIR [--weights W] [--no_refine] [--ransac_runs N]
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:?usage: scripts/dev_benchmarks.sh OUT_DIR [loflat_eval_pairs options]}
shift
S=${LOFLAT_SHARED_DIR:-../shared}/data
bin=${LOFLAT_BUILD_DIR:-build}/bin/loflat_eval_pairs
[ -x "$bin" ] || { echo "dev_benchmarks: $bin is not built" >&2; exit 1; }
[ -d "$S/scenes" ] || { echo "dev_benchmarks: $S/scenes is missing" >&2; exit 1; }
mkdir -p "$out"
# name | resize | benchmark arguments
benchmarks=(
  "fountain-P11|840|--scene strecha:$S/scenes/fountain-P11/images:$S/scenes/fountain-P11/gt_dense_cameras"
  "Herz-Jesus-P8|840|--scene strecha:$S/scenes/Herz-Jesus-P8/images:$S/scenes/Herz-Jesus-P8/gt_dense_cameras"
  "templeRing|840|--scene middlebury:$S/scenes/templeRing/templeR_par.txt"
  "graf|840|--homography $S/homography/graf"
  "kermit|640|--scene bundler:$S/scenes/kermit/images:$S/scenes/kermit/bundle.out"
  "rgbd_room|640|--scene rgbd:$S/scenes/rgbd_room:518,519,325.5,253.5"
  "megadepth_pair|840|--scene megadepth_pair:$S/scenes/megadepth_pair"
)
start=$(date +%s)
for i in "${!benchmarks[@]}"; do
  IFS='|' read -r name resize args <<<"${benchmarks[$i]}"
  echo "dev_benchmarks: [$((i + 1))/${#benchmarks[@]}] $name ($(($(date +%s) - start)) s so far)" >&2
  # shellcheck disable=SC2086
  "$bin" $args --resize "$resize" --report "$out/$name.json" "$@" > "$out/$name.txt"
done
python3 - "$out" "${benchmarks[@]}" <<'PY' > "$out/summary.md"
import json, sys
out = sys.argv[1]
print("| benchmark (pairs) | metric | LoFLAT | SIFT | LoFLAT matches / pair | LoFLAT within 3 px |")
print("|---|---|---|---|---|---|")
for spec in sys.argv[2:]:
    name = spec.split("|")[0]
    d = json.load(open(f"{out}/{name}.json"))
    unit = d["unit"]
    th = [int(t) for t in d["thresholds"]]
    metric = "AUC@" + "/".join(map(str, th)) + (" deg" if unit == "deg" else " px")
    m = {x["name"]: x for x in d["matchers"]}
    def auc(x):
        a = x["auc_percent"]
        return " / ".join(f"{a[f'auc@{t}']:.1f}" for t in th)
    lo, si = m["loflat"], m["sift"]
    dc = lo.get("depth_check")
    share = f"{dc['share_within_percent']:.1f}%" if dc else "-"
    print(f"| {name} ({lo['pairs']}) | {metric} | {auc(lo)} | {auc(si)} | {lo['mean_matches']:.0f} | {share} |")
PY
cat "$out/summary.md"
echo "dev_benchmarks: done in $(($(date +%s) - start)) s; weights: $(python3 -c "import json;print(json.load(open('$out/fountain-P11.json'))['matchers'][0]['description'])")" >&2
