#!/usr/bin/env bash
# Builds a COLMAP release from source into a prefix outside this repository, CPU only (no CUDA,
# no GUI, no OpenGL), with Debian bookworm's packages, so that tests can run against a COLMAP
# newer than the packaged 3.8 (see tests/newer_colmap_*.sh and LOFLAT_COLMAP_NEW).
#
#   scripts/build_colmap.sh [options] VERSION PREFIX
#     VERSION  a release tag of colmap/colmap, e.g. 3.13.0, 3.12.6, 3.11.1 (a "v" prefix is
#              accepted)
#     PREFIX   the install prefix; the binary ends up in PREFIX/bin/colmap
#   --source GITDIR    a git directory (bare or not) of github.com/colmap/colmap holding the tag;
#                      default $COLMAP_GIT_DIR or /work/.mirror/colmap+colmap/repo (a local
#                      mirror of the repository). Nothing is downloaded by this script.
#   --poselib GITDIR   a git directory of github.com/PoseLib/PoseLib holding the commit that the
#                      release pins in src/thirdparty/CMakeLists.txt (3.11+ fetch PoseLib through
#                      CMake's FetchContent; it is not packaged by Debian, so its pinned commit
#                      is exported from this git directory and handed to CMake through
#                      FETCHCONTENT_SOURCE_DIR_POSELIB); default $POSELIB_GIT_DIR or
#                      /work/.mirror/PoseLib+PoseLib/repo
#   --work DIR         where sources and the build tree go (default PREFIX.build)
#   --jobs N           parallel compile jobs (default 2)
#   --no-apt           do not apt-get install the build dependencies
#
# faiss (3.12+ fetch a fork through FetchContent) comes from Debian's libfaiss-dev instead
# (FETCH_FAISS=OFF), and FETCHCONTENT_FULLY_DISCONNECTED=ON makes any other download a
# configure error rather than a silent network access.
set -euo pipefail

usage() {
  sed -n '2,/^set -euo/p' "$0" | sed -e '$d' -e 's/^# \{0,1\}//' >&2
  exit 2
}

source_git="${COLMAP_GIT_DIR:-/work/.mirror/colmap+colmap/repo}"
poselib_git="${POSELIB_GIT_DIR:-/work/.mirror/PoseLib+PoseLib/repo}"
work=""
jobs=2
use_apt=1
positional=()
while [ $# -gt 0 ]; do
  case "$1" in
    --source) source_git="$2"; shift 2 ;;
    --poselib) poselib_git="$2"; shift 2 ;;
    --work) work="$2"; shift 2 ;;
    --jobs) jobs="$2"; shift 2 ;;
    --no-apt) use_apt=0; shift ;;
    -h|--help) usage ;;
    -*) echo "build_colmap: unknown option '$1'" >&2; usage ;;
    *) positional+=("$1"); shift ;;
  esac
done
[ "${#positional[@]}" -eq 2 ] || usage
version="${positional[0]#v}"
prefix="$(realpath -m "${positional[1]}")"
work="$(realpath -m "${work:-${prefix}.build}")"

repo_root="$(cd "$(dirname "$0")/.." && pwd)"
case "$prefix/" in
  "$repo_root"/*) echo "build_colmap: PREFIX '$prefix' is inside the repository" >&2; exit 2 ;;
esac
case "$work/" in
  "$repo_root"/*) echo "build_colmap: --work '$work' is inside the repository" >&2; exit 2 ;;
esac

if ! git -C "$source_git" rev-parse --git-dir >/dev/null 2>&1; then
  echo "build_colmap: --source '$source_git' is not a git directory of colmap/colmap" >&2
  exit 2
fi
tag=""
for candidate in "$version" "v$version"; do
  if git -C "$source_git" rev-parse -q --verify "refs/tags/$candidate^{commit}" >/dev/null; then
    tag="$candidate"
    break
  fi
done
if [ -z "$tag" ]; then
  echo "build_colmap: '$source_git' has no tag $version; its release tags:" >&2
  git -C "$source_git" tag | grep -E '^v?[0-9]+\.[0-9]+' | sort -V | tr '\n' ' ' >&2
  echo >&2
  exit 2
fi

if [ "$use_apt" -eq 1 ]; then
  # COLMAP's find_package list (cmake/FindDependencies.cmake), minus GUI, CUDA, CGAL, download.
  deps=(build-essential cmake ninja-build git libboost-program-options-dev libboost-graph-dev
        libboost-system-dev libeigen3-dev libfreeimage-dev libmetis-dev libgoogle-glog-dev
        libgflags-dev libsqlite3-dev libceres-dev libflann-dev libfaiss-dev)
  missing=()
  for package in "${deps[@]}"; do
    dpkg -s "$package" >/dev/null 2>&1 || missing+=("$package")
  done
  if [ "${#missing[@]}" -gt 0 ]; then
    sudo=""
    [ "$(id -u)" -ne 0 ] && sudo="sudo"
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -q --no-install-recommends \
      "${missing[@]}"
  fi
fi

src="$work/colmap-$version-src"
build="$work/colmap-$version-build"
rm -rf "$src"
mkdir -p "$src" "$build"
echo "build_colmap: exporting tag $tag ($(git -C "$source_git" rev-parse "$tag^{commit}")) of" \
  "$source_git into $src"
git -C "$source_git" archive --format=tar "$tag" | tar -x -C "$src"

cmake_args=()
thirdparty="$src/src/thirdparty/CMakeLists.txt"
poselib_commit=""
if [ -f "$thirdparty" ]; then
  poselib_commit="$(grep -o 'PoseLib/archive/[0-9a-f]\{40\}' "$thirdparty" | head -1 | sed 's|.*/||')"
fi
if [ -n "$poselib_commit" ]; then
  if ! git -C "$poselib_git" rev-parse -q --verify "$poselib_commit^{commit}" >/dev/null 2>&1; then
    echo "build_colmap: COLMAP $version pins PoseLib $poselib_commit, which '$poselib_git'" \
      "lacks (pass a git directory of PoseLib/PoseLib with --poselib)" >&2
    exit 2
  fi
  poselib_src="$work/poselib-$poselib_commit"
  rm -rf "$poselib_src"
  mkdir -p "$poselib_src"
  echo "build_colmap: exporting PoseLib $poselib_commit from $poselib_git"
  git -C "$poselib_git" archive --format=tar "$poselib_commit" | tar -x -C "$poselib_src"
  cmake_args+=("-DFETCHCONTENT_SOURCE_DIR_POSELIB=$poselib_src")
fi

cmake -S "$src" -B "$build" -G Ninja \
  -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_INSTALL_PREFIX="$prefix" \
  -DCUDA_ENABLED=OFF -DGUI_ENABLED=OFF -DOPENGL_ENABLED=OFF -DCGAL_ENABLED=OFF \
  -DDOWNLOAD_ENABLED=OFF -DTESTS_ENABLED=OFF -DCCACHE_ENABLED=OFF -DIPO_ENABLED=OFF \
  -DFETCH_FAISS=OFF -DFETCHCONTENT_FULLY_DISCONNECTED=ON \
  "${cmake_args[@]}"
ninja -C "$build" -j "$jobs" install

echo "build_colmap: installed $prefix/bin/colmap:"
"$prefix/bin/colmap" help 2>&1 | head -n 2
