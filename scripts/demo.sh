#!/usr/bin/env bash
# The built-in demo: a synthetic pair of a procedural texture related by a known homography,
# matched by loflat_match with the shipped default weights, written to out/demo/.
set -euo pipefail
cd "$(dirname "$0")/.."
build_dir=${LOFLAT_BUILD_DIR:-build}
out=out/demo
"$build_dir/matcher/loflat_synth_pair" "$out"
"$build_dir/matcher/loflat_match" "$out/image0.png" "$out/image1.png" \
  --out "$out/matches.txt" --viz "$out/matches.png" "$@"
echo "demo: matches in $out/matches.txt, picture in $out/matches.png, ground truth in $out/H_0to1.txt"
