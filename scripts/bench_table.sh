#!/usr/bin/env bash
# Raw loflat_bench runs beyond docs/performance.md's (scripts/performance_report.sh writes that):
# both presets on every path at 640x480 (2 and 1 threads), 840x840 and 1600x1200, and the
# bf16-vs-fp32 agreement with the shipped weights. Writes one text file per run into OUT
# (default build/bench) and prints the per-pair summaries.
# Run alone: other processes on the cores change every figure.
set -euo pipefail
cd "$(dirname "$0")/.."
bench=${LOFLAT_BUILD_DIR:-build}/bin/loflat_bench
[ -x "$bench" ] || { echo "bench_table: $bench is not built" >&2; exit 1; }
out=${1:-build/bench}
mkdir -p "$out"
for c in loflat loflat-s; do
  "$bench" --config "$c" --size 640x480 --threads 2 --repeats 3 --paths fp32,bf16,bf16all \
    --no_accuracy > "$out/b640_$c.txt" 2>&1
  "$bench" --config "$c" --size 640x480 --threads 1 --repeats 2 --paths fp32,bf16 \
    --no_accuracy > "$out/b640_1thread_$c.txt" 2>&1
  "$bench" --config "$c" --size 840x840,1600x1200 --threads 2 --repeats 1 --paths fp32,bf16 \
    --no_accuracy > "$out/blarge_$c.txt" 2>&1
done
"$bench" --weights "models/$(cat models/DEFAULT)" --size 640x480 --threads 2 --repeats 2 \
  --paths fp32,bf16,bf16all > "$out/b640_trained.txt" 2>&1
for f in "$out"/*.txt; do
  echo "== $f"
  grep -E "^config|per image|^(fp32|bf16|bf16all) |vs fp32|peak resident" "$f"
done
