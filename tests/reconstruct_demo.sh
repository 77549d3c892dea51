#!/usr/bin/env bash
# reconstruct_demo.sh RECONSTRUCT RENDER_SCENE COLMAP_MATCH OUTDIR: the LoFLAT half of
# loflat_reconstruct end to end on 4 small rendered views with ground truth. Without trained
# weights the matches are meaningless, so the model may be empty: the run must still finish,
# write an honest report (0 registered is fine, with a warning) and exit 0.
# Exit 77 (skipped) without colmap or a built loflat_colmap_match.
set -u
reconstruct=$1 render=$2 match=$3 out=$4
command -v colmap > /dev/null || { echo "skip: colmap is not on PATH"; exit 77; }
[ -x "$match" ] || { echo "skip: $match is not built"; exit 77; }
rm -rf "$out" && mkdir -p "$out" || exit 1
"$render" "$out/scene" --views 4 --size 320x240 --seed 1 > /dev/null || exit 1

"$reconstruct" --image_path "$out/scene/images" --gt "strecha:$out/scene/gt" \
  --workspace "$out/ws" --matcher loflat --resize 320 --threads 2 --match_tool "$match" \
  > "$out/stdout.txt" 2> "$out/stderr.txt"
code=$?
if [ "$code" -ne 0 ]; then
  echo "loflat_reconstruct exited $code"; cat "$out/stdout.txt" "$out/stderr.txt"; exit 1
fi
for file in report.json report.md pose_error_curves.png top_view_loflat.png \
            loflat/database.db loflat/colmap.log; do
  [ -s "$out/ws/$file" ] || { echo "missing or empty: $out/ws/$file"; exit 1; }
done
grep -q "\[loflat\] mapper done\|\[loflat\] mapper failed" "$out/stderr.txt" ||
  { echo "no mapper progress line:"; cat "$out/stderr.txt"; exit 1; }

/usr/bin/env python3 - "$out/ws" <<'EOF' || exit 1
import json, os, sys
ws = sys.argv[1]
report = json.load(open(os.path.join(ws, "report.json")))
(m,) = report["matchers"]
assert m["matcher"] == "loflat", m["matcher"]
assert m["total_images"] == 4, m["total_images"]
assert 0 <= m["registered_images"] <= 4, m["registered_images"]
gt = m["ground_truth"]
assert gt["gt_images"] == 4 and gt["pairs"] == 6, gt
assert gt["registered"] == m["registered_images"], (gt["registered"], m["registered_images"])
assert [s["name"] for s in m["stages"]] == ["loflat_colmap_match", "mapper"], m["stages"]
assert all(0 <= a <= 1 for a in gt["auc"].values()), gt["auc"]
if m["registered_images"] == 0:
    assert m["models"] == 0 and m["points"] == 0 and m["warnings"], m
    assert all(a == 0 for a in gt["auc"].values()), gt["auc"]
md = open(os.path.join(ws, "report.md")).read()
row = "| registered / total images | %d / 4 |" % m["registered_images"]
assert row in md, md
print("ok: loflat registered %d/4, AUC@5 %.3f" % (m["registered_images"], gt["auc"]["5"]))
EOF
