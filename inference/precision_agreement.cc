#include "inference/precision_agreement.h"

#include <map>
#include <vector>

#include "common/statistics.h"

namespace loflat {

namespace F = torch::nn::functional;

ShiftedPair MakeShiftedTexturePair(int width, int height, int64_t shift_x, int64_t shift_y) {
  const auto octave = [&](int cell) {
    const torch::Tensor noise =
        torch::rand({1, 1, (height + 32) / cell + 1, (width + 32) / cell + 1});
    return F::interpolate(noise, F::InterpolateFuncOptions()
                                     .size(std::vector<int64_t>{height + 32, width + 32})
                                     .mode(torch::kBicubic)
                                     .align_corners(false));
  };
  const torch::Tensor texture = (0.5 * octave(4) + 0.5 * octave(16)).clamp(0, 1);
  ShiftedPair pair;
  pair.image0 = texture.slice(2, 0, height).slice(3, 0, width).contiguous();
  pair.image1 =
      texture.slice(2, shift_y, shift_y + height).slice(3, shift_x, shift_x + width).contiguous();
  return pair;
}

MatchAgreement CompareMatches(const MatchOutput& reference, const MatchOutput& other) {
  MatchAgreement agreement;
  agreement.reference_matches = reference.coarse.size();
  agreement.other_matches = other.coarse.size();
  std::map<int64_t, int64_t> by_token;
  for (int64_t k = 0; k < reference.coarse.size(); ++k) {
    by_token[reference.coarse.i_ids[k].item<int64_t>()] = k;
  }
  std::vector<double> differences;
  for (int64_t k = 0; k < other.coarse.size(); ++k) {
    const auto it = by_token.find(other.coarse.i_ids[k].item<int64_t>());
    if (it == by_token.end() || reference.coarse.j_ids[it->second].item<int64_t>() !=
                                    other.coarse.j_ids[k].item<int64_t>()) {
      continue;
    }
    ++agreement.identical;
    differences.push_back(
        (other.mkpts1_f[k] - reference.mkpts1_f[it->second]).norm().item<double>());
  }
  agreement.median_refined_difference_px = differences.empty() ? 0.0 : Median(differences);
  return agreement;
}

}  // namespace loflat
