#!/usr/bin/env bash
# The built-in demo, on data the project makes itself (no downloads, no ../shared):
#  1. a synthetic pair of a procedural texture related by a known homography, matched by
#     loflat_match -> out/demo/pair/{matches.txt,matches.png,H_0to1.txt};
#  2. the main job: loflat_reconstruct --demo renders an 8-view piecewise-planar scene with known
#     cameras and reconstructs it with LoFLAT (loflat_colmap_match + colmap mapper) and with
#     COLMAP's own SIFT pipeline -> out/demo/reconstruction/{report.md,report.json,*.png}.
# Extra arguments go to loflat_reconstruct (e.g. --matcher loflat, --resize 640).
set -euo pipefail
cd "$(dirname "$0")/.."
build_dir=${LOFLAT_BUILD_DIR:-build}
out=out/demo
"$build_dir/bin/loflat_synth_pair" "$out/pair"
"$build_dir/bin/loflat_match" "$out/pair/image0.png" "$out/pair/image1.png" \
  --out "$out/pair/matches.txt" --viz "$out/pair/matches.png"
echo "demo: pair matches in $out/pair/matches.txt, picture in $out/pair/matches.png"
"$build_dir/bin/loflat_reconstruct" --demo --workspace "$out/reconstruction" \
  --matcher both --resize 640 "$@"
echo "demo: reconstruction report in $out/reconstruction/report.md"
