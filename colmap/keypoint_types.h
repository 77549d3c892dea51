// Keypoints and matches as COLMAP's database stores them.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

namespace loflat {

using IndexPairs = std::vector<std::array<uint32_t, 2>>;  // (keypoint in a, keypoint in b)
using Keypoints2D = std::vector<std::array<float, 2>>;    // COLMAP convention (+0.5)

}  // namespace loflat
