#include "inference/anchor_lattice.h"

#include <algorithm>
#include <cmath>

#include "model/model_config.h"

namespace loflat {

std::vector<PointMatch> KeepAnchoredOnLattice(std::vector<PointMatch> matches,
                                              const ImageTransform& transform0, int stride) {
  if (stride <= 1) return matches;
  constexpr double kCell = ModelConfig::kCoarseStride;
  const auto off_lattice = [&](const PointMatch& m) {
    const cv::Point2d model = transform0.ToModel({m.x0, m.y0});
    const long cx = std::lround(model.x / kCell), cy = std::lround(model.y / kCell);
    return cx % stride != 0 || cy % stride != 0;
  };
  matches.erase(std::remove_if(matches.begin(), matches.end(), off_lattice), matches.end());
  return matches;
}

}  // namespace loflat
