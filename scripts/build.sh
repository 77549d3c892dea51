#!/usr/bin/env bash
# Configures (Release, Ninja) and builds the project into build/ (or $LOFLAT_BUILD_DIR).
set -euo pipefail
cd "$(dirname "$0")/.."
build_dir=${LOFLAT_BUILD_DIR:-build}
cmake -S . -B "$build_dir" -G Ninja -DCMAKE_BUILD_TYPE=Release
cmake --build "$build_dir" -j "$(nproc)"
