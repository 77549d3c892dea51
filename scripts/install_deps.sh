#!/usr/bin/env bash
# Installs every Debian bookworm package loflat-colmap needs and selects OpenBLAS as the system
# BLAS/LAPACK (LibTorch's fp32 GEMM is ~5x slower on ATLAS). Idempotent; needs root (or sudo).
set -euo pipefail

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi

PACKAGES=(
  build-essential cmake ninja-build pkg-config git clang-format
  colmap
  libtorch-dev
  libopencv-dev
  libceres-dev libeigen3-dev
  libsqlite3-dev sqlite3 nlohmann-json3-dev
  libgtest-dev libgmock-dev
  libopenblas0-pthread libopenblas-pthread-dev
  python3 python3-torch python3-numpy
  slurm-wlm slurm-client munge
)

export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -q
$SUDO apt-get install -y -q --no-install-recommends "${PACKAGES[@]}"

# Make OpenBLAS (pthread) the selected provider of libblas.so.3 and liblapack.so.3.
arch_dir="/usr/lib/$(dpkg-architecture -qDEB_HOST_MULTIARCH 2>/dev/null || echo x86_64-linux-gnu)"
for lib in libblas.so.3 liblapack.so.3; do
  candidate="${arch_dir}/openblas-pthread/${lib}"
  if [ -e "$candidate" ]; then
    $SUDO update-alternatives --set "${lib}-$(basename "$arch_dir")" "$candidate" >/dev/null
  fi
done
echo "install_deps: selected BLAS: $(readlink -f "${arch_dir}/libblas.so.3")"
