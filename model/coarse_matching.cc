#include "model/coarse_matching.h"

namespace loflat {

torch::Tensor DualSoftmaxConfidence(const torch::Tensor& f0, const torch::Tensor& f1,
                                    const torch::Tensor& mask0, const torch::Tensor& mask1,
                                    double temperature) {
  const double channels = static_cast<double>(f0.size(2));
  torch::Tensor sim = torch::bmm(f0, f1.transpose(1, 2)) / (channels * temperature);
  if (!mask0.defined() || !mask1.defined()) return torch::softmax(sim, 1) * torch::softmax(sim, 2);
  const torch::Tensor invalid = (mask0.unsqueeze(2) & mask1.unsqueeze(1)).logical_not();
  sim = sim.masked_fill(invalid, -1e9);
  // Rows and columns of padded tokens would otherwise get a uniform, non-zero confidence.
  return (torch::softmax(sim, 1) * torch::softmax(sim, 2)).masked_fill(invalid, 0.0);
}

torch::Tensor BorderAllowedCells(const torch::Tensor& mask, GridSize grid, int64_t batch, int bd) {
  const auto long_opts = torch::TensorOptions().dtype(torch::kLong);
  torch::Tensor h_valid = torch::full({batch, 1, 1}, grid.height, long_opts);
  torch::Tensor w_valid = torch::full({batch, 1, 1}, grid.width, long_opts);
  if (mask.defined()) {
    const torch::Tensor m = mask.view({batch, grid.height, grid.width}).to(torch::kLong);
    h_valid = std::get<0>(m.sum(1).max(1)).view({batch, 1, 1});  // longest valid column
    w_valid = std::get<0>(m.sum(2).max(1)).view({batch, 1, 1});  // longest valid row
  }
  const torch::Tensor y = torch::arange(grid.height, long_opts).view({1, -1, 1});
  const torch::Tensor x = torch::arange(grid.width, long_opts).view({1, 1, -1});
  const torch::Tensor allowed = (y >= bd) & (y < h_valid - bd) & (x >= bd) & (x < w_valid - bd);
  return allowed.reshape({batch, grid.tokens()});
}

CoarseMatches ExtractCoarseMatches(const torch::Tensor& conf, GridSize grid0, GridSize grid1,
                                   const torch::Tensor& mask0, const torch::Tensor& mask1,
                                   double threshold, int border_rm) {
  torch::NoGradGuard no_grad;
  const int64_t batch = conf.size(0);
  torch::Tensor candidate = conf > threshold;
  if (mask0.defined() && mask1.defined()) {
    candidate = candidate & mask0.unsqueeze(2) & mask1.unsqueeze(1);
  }
  if (border_rm > 0) {
    candidate = candidate & BorderAllowedCells(mask0, grid0, batch, border_rm).unsqueeze(2) &
                BorderAllowedCells(mask1, grid1, batch, border_rm).unsqueeze(1);
  }
  candidate = candidate & (conf == std::get<0>(conf.max(2, /*keepdim=*/true))) &
              (conf == std::get<0>(conf.max(1, /*keepdim=*/true)));

  // argmax of a bool row returns its first true column.
  const auto [row_any, row_first] = candidate.max(2);
  const torch::Tensor where = torch::nonzero(row_any);  // [M, 2] (b, i)
  CoarseMatches matches;
  matches.b_ids = where.select(1, 0).contiguous();
  matches.i_ids = where.select(1, 1).contiguous();
  matches.j_ids = row_first.index({matches.b_ids, matches.i_ids});
  matches.mconf = conf.index({matches.b_ids, matches.i_ids, matches.j_ids});
  return matches;
}

torch::Tensor CellToPixel(const torch::Tensor& ids, GridSize grid, int stride) {
  const torch::Tensor x = torch::remainder(ids, grid.width);
  const torch::Tensor y = torch::div(ids, grid.width, "floor");
  return torch::stack({x, y}, 1).to(torch::kFloat32) * stride;
}

}  // namespace loflat
