#!/usr/bin/env bash
# Runs `loflat_reconstruct --matcher both` (LoFLAT's default pipeline and COLMAP's SIFT in the same
# run) on the dev scenes with ground truth and writes OUT_DIR/<scene>/ (the workspaces and their
# reports) and OUT_DIR/summary.md, a markdown table of both matchers' figures.
#   scripts/dev_reconstructions.sh OUT_DIR [loflat_reconstruct options for the LoFLAT side]
# Run alone: other processes on the cores change the times.
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:?usage: scripts/dev_reconstructions.sh OUT_DIR [loflat_reconstruct options]}
shift
S=${LOFLAT_SHARED_DIR:-../shared}/data/scenes
bin=${LOFLAT_BUILD_DIR:-build}/bin/loflat_reconstruct
[ -x "$bin" ] || { echo "dev_reconstructions: $bin is not built" >&2; exit 1; }
[ -d "$S" ] || { echo "dev_reconstructions: $S is missing" >&2; exit 1; }
command -v python3 > /dev/null || { echo "dev_reconstructions: python3 is missing" >&2; exit 1; }
mkdir -p "$out"
# name | images | ground truth
scenes=(
  "fountain-P11|$S/fountain-P11/images|strecha:$S/fountain-P11/gt_dense_cameras"
  "Herz-Jesus-P8|$S/Herz-Jesus-P8/images|strecha:$S/Herz-Jesus-P8/gt_dense_cameras"
  "templeRing|$S/templeRing|middlebury:$S/templeRing/templeR_par.txt"
  "kermit|$S/kermit/images|bundler:$S/kermit/bundle.out"
)
start=$(date +%s)
for i in "${!scenes[@]}"; do
  IFS='|' read -r name images gt <<<"${scenes[$i]}"
  echo "dev_reconstructions: [$((i + 1))/${#scenes[@]}] $name ($(($(date +%s) - start)) s so far)" >&2
  rm -rf "${out:?}/$name"
  echo "$bin --image_path $images --workspace $out/$name --matcher both --gt $gt $*" > "$out/$name.cmd"
  "$bin" --image_path "$images" --workspace "$out/$name" --matcher both --gt "$gt" "$@" \
    > "$out/$name.log" 2>&1 || { echo "dev_reconstructions: $name failed; see $out/$name.log" >&2; exit 1; }
done
python3 - "$out" "${scenes[@]}" <<'PY'
import json, os, sys
out, scenes = sys.argv[1], [s.split("|")[0] for s in sys.argv[2:]]
rows = []
for name in scenes:
    with open(os.path.join(out, name, "report.json")) as f:
        report = json.load(f)
    by = {m["matcher"]: m for m in report["matchers"]}
    def cell(key, fmt):
        return " / ".join(fmt(by[m]) for m in ("loflat", "sift"))
    def stage(m, step):
        return sum(s["seconds"] for s in m["stages"] if s["name"] == step)
    def auc(m, t):
        return 100 * m["ground_truth"]["auc"][t] if m.get("ground_truth") else 0.0
    def worst(m):
        errs = [i["rotation_error_deg"] for i in m["ground_truth"]["images"] if i["registered"]]
        return max(errs) if errs else float("nan")
    rows.append([
        name,
        cell("reg", lambda m: f"{m['registered_images']}/{m['total_images']}"),
        cell("auc1", lambda m: f"{auc(m, '1'):.1f}"),
        cell("auc5", lambda m: f"{auc(m, '5'):.1f}"),
        cell("worst", lambda m: f"{worst(m):.2f}"),
        cell("points", lambda m: f"{m['points']}"),
        cell("track", lambda m: f"{m['mean_track_length']:.2f}"),
        cell("reproj", lambda m: f"{m['mean_reprojection_error']:.3f}"),
        cell("mapper", lambda m: f"{stage(m, 'mapper'):.1f}"),
        cell("total", lambda m: f"{m['total_seconds']:.0f}"),
        str(len(by["loflat"]["doubted_cameras"])),
    ])
head = ["scene", "registered", "AUC@1", "AUC@5", "worst rotation (deg)", "3D points",
        "track length", "reprojection (px)", "mapper (s)", "total (s)", "LoFLAT cameras doubted"]
with open(os.path.join(out, "summary.md"), "w") as f:
    f.write("Each cell: LoFLAT / COLMAP SIFT of the same run.\n\n")
    f.write("| " + " | ".join(head) + " |\n|" + "---|" * len(head) + "\n")
    for r in rows:
        f.write("| " + " | ".join(r) + " |\n")
print(open(os.path.join(out, "summary.md")).read())
PY
