#!/usr/bin/env bash
# Before/after speed on this machine: two (or more) loflat_bench binaries alternating, one run
# each per preset and round, so that the machine's drift over minutes hits all of them alike.
# Usage: scripts/bench_ab.sh ROUNDS BENCH_A BENCH_B [...] > out.txt
# Prints each run's bf16 stage rows and per-pair line (640x480, 2 threads); compare the medians
# over rounds. Run alone: other processes on the cores change every figure.
set -euo pipefail
if [ $# -lt 3 ]; then
  echo "usage: $0 ROUNDS BENCH_A BENCH_B [...]" >&2
  exit 2
fi
rounds=$1
shift
for bench in "$@"; do
  [ -x "$bench" ] || { echo "$0: $bench is not an executable" >&2; exit 2; }
done
for round in $(seq "$rounds"); do
  for config in loflat loflat-s; do
    repeats=5
    [ "$config" = loflat-s ] && repeats=9
    for bench in "$@"; do
      echo "== $bench $config round $round $(date +%T)"
      "$bench" --config "$config" --size 640x480 --threads 2 --repeats "$repeats" --paths bf16 \
        --no_accuracy 2>&1 | grep -E "^(measured|peaks again|the peaks|backbone|coarse|fine|bf16) "
    done
  done
done
