#!/usr/bin/env bash
# demo_smoke.sh SYNTH MATCH WORKDIR: the README's main job at a small size: a synthetic pair,
# then loflat_match with a match file and a picture. Checks the outputs' form.
set -euo pipefail
synth=$1 match=$2 work=$3
rm -rf "$work" && mkdir -p "$work"
"$synth" "$work/pair" --size 320x240 --seed 3
"$match" "$work/pair/image0.png" "$work/pair/image1.png" --config loflat-s --resize 320 \
  --threshold 0 --out "$work/matches.txt" --viz "$work/matches.png" --threads 2
lines=$(wc -l <"$work/matches.txt")
[ "$lines" -gt 0 ] || { echo "no matches written"; exit 1; }
if awk 'NF != 5 || $1 < -0.5 || $1 > 319.5 || $2 < -0.5 || $2 > 239.5 || $5 < 0 || $5 > 1 {bad=1}
        END {exit !bad}' "$work/matches.txt"; then
  echo "malformed or out-of-image match lines"; exit 1
fi
[ -s "$work/matches.png" ] || { echo "no picture written"; exit 1; }
head -c 8 "$work/matches.png" | od -An -c | grep -q 'P   N   G' || { echo "not a PNG"; exit 1; }
echo "ok: $lines matches, picture $(stat -c %s "$work/matches.png") bytes"
