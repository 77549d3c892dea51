// The MegaDepth-1500 relative pose benchmark (LOFLAT_SPEC.md section 4) from its pair list,
// ../shared/data/megadepth1500/pairs.tsv, and a MegaDepth root holding the images.
//
// TSV: lines starting with '#' are comments (the header); each other line holds 12 tab-separated
// fields: scene file, pair index, idx0, idx1, overlap, image0, image1 (relative to the root),
// K0, K1 (comma-separated, row-major 9), T0, T1 (world-to-camera, row-major 16) and
// T_0to1 = T1 inv(T0) (row-major 16).
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "evaluation/pair_benchmark.h"

namespace loflat {

struct MegaDepthPair {
  int line = 0;            // 1-based line of the TSV
  std::string scene_file;  // e.g. "0022_0.1_0.3"
  int pair_index = 0, idx0 = 0, idx1 = 0;
  double overlap = 0;
  std::string image0, image1;  // relative to the MegaDepth root
  Eigen::Matrix3d K0, K1;      // original-resolution intrinsics
  Eigen::Matrix4d T0, T1;      // world-to-camera
  Eigen::Matrix4d T_0to1;      // as listed; checked against T1 inv(T0)
};

// Parses and checks every row: field count, numbers, K with last row (0, 0, 1) and positive
// focals, T with a rotation block (orthonormal to 1e-5, det +1) and last row (0, 0, 0, 1), and
// T_0to1 = T1 inv(T0) to 1e-6 relative. Throws std::runtime_error naming the file and line.
std::vector<MegaDepthPair> ReadMegaDepthPairs(const std::string& tsv_path);

// The identifier that spec 4.4 deduplicates on (LoFTR joins the two image paths with '#').
std::string MegaDepthPairIdentifier(const MegaDepthPair& pair);

// The benchmark: rows whose identifier was already seen are dropped first (counted in
// duplicate_pairs_removed), images are numbered in order of first appearance with their
// camera (K, R, t from T; image_path = root / image), pairs keep the file order, labels are
// "<scene file>#<pair index>", thresholds 5/10/20 deg, name = the TSV's folder name.
// Throws std::runtime_error if `root` is not a folder, if an image appears with two different
// cameras, or if images are missing under `root` (how many, and the first one with its line).
PairBenchmark LoadMegaDepthBenchmark(const std::string& tsv_path, const std::string& root);

}  // namespace loflat
