#include "training/supervision.h"

#include <limits>

namespace loflat {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// Nearest cell of each point on a grid of `stride`, -1 where the point is NaN or off the grid.
torch::Tensor NearestCell(const torch::Tensor& points, GridSize grid, int stride) {
  const torch::Tensor cell = torch::round(points / stride);
  const torch::Tensor x = cell.select(1, 0), y = cell.select(1, 1);
  const torch::Tensor inside = (x >= 0) & (x < grid.width) & (y >= 0) & (y < grid.height);
  const torch::Tensor id = (y * grid.width + x).nan_to_num(-1).to(torch::kLong);
  return torch::where(inside, id, torch::full_like(id, -1));
}

torch::Tensor GridPoints(GridSize grid, int stride) {
  const torch::Tensor ids = torch::arange(grid.tokens(), torch::kLong);
  return CellToPixel(ids, grid, stride).to(torch::kFloat64);
}

}  // namespace

torch::Tensor ApplyHomographyToPoints(const cv::Matx33d& H, const torch::Tensor& points,
                                      cv::Size bounds) {
  const torch::Tensor h = torch::from_blob(const_cast<double*>(H.val), {3, 3}, torch::kFloat64);
  const torch::Tensor homogeneous =
      torch::cat({points, torch::ones({points.size(0), 1}, torch::kFloat64)}, 1);
  const torch::Tensor mapped = torch::matmul(homogeneous, h.t());
  const torch::Tensor w = mapped.select(1, 2);
  const torch::Tensor xy = mapped.slice(1, 0, 2) / w.unsqueeze(1);
  const torch::Tensor x = xy.select(1, 0), y = xy.select(1, 1);
  const torch::Tensor valid = (w > 1e-9) & (x >= -0.5) & (x <= bounds.width - 0.5) & (y >= -0.5) &
                              (y <= bounds.height - 0.5);
  return torch::where(valid.unsqueeze(1), xy, torch::full_like(xy, kNaN));
}

HomographyGeometry::HomographyGeometry(const cv::Matx33d& H_0to1, cv::Size size0, cv::Size size1)
    : H_0to1_(H_0to1), H_1to0_(H_0to1.inv()), size0_(size0), size1_(size1) {}

torch::Tensor HomographyGeometry::Warp0To1(const torch::Tensor& points0) const {
  return ApplyHomographyToPoints(H_0to1_, points0, size1_);
}

torch::Tensor HomographyGeometry::Warp1To0(const torch::Tensor& points1) const {
  return ApplyHomographyToPoints(H_1to0_, points1, size0_);
}

CoarseSupervision BuildCoarseSupervision(const std::vector<const PairGeometry*>& geometry,
                                         GridSize grid0, GridSize grid1, int stride) {
  const auto batch = static_cast<int64_t>(geometry.size());
  CoarseSupervision sup;
  sup.conf_gt = torch::zeros({batch, grid0.tokens(), grid1.tokens()});
  sup.warped0 = torch::empty({batch, grid0.tokens(), 2}, torch::kFloat64);
  std::vector<torch::Tensor> b_ids, i_ids, j_ids;
  const torch::Tensor points0 = GridPoints(grid0, stride), points1 = GridPoints(grid1, stride);
  for (int64_t b = 0; b < batch; ++b) {
    const torch::Tensor warped0 = geometry[b]->Warp0To1(points0);
    sup.warped0[b].copy_(warped0);
    const torch::Tensor nn1 = NearestCell(warped0, grid1, stride);                         // [L]
    const torch::Tensor nn0 = NearestCell(geometry[b]->Warp1To0(points1), grid0, stride);  // [S]
    const torch::Tensor i = torch::nonzero(nn1 >= 0).view({-1});
    const torch::Tensor j = nn1.index({i});
    const torch::Tensor mutual = nn0.index({j}) == i;
    const torch::Tensor gi = i.index({mutual}), gj = j.index({mutual});
    sup.conf_gt[b].index_put_({gi, gj}, 1.0f);
    b_ids.push_back(torch::full_like(gi, b));
    i_ids.push_back(gi);
    j_ids.push_back(gj);
  }
  sup.matches.b_ids = torch::cat(b_ids);
  sup.matches.i_ids = torch::cat(i_ids);
  sup.matches.j_ids = torch::cat(j_ids);
  sup.matches.mconf = torch::ones({sup.matches.b_ids.size(0)});
  return sup;
}

torch::Tensor FineTargets(const CoarseSupervision& sup, const CoarseMatches& matches,
                          GridSize grid1, int stride, double radius_px) {
  const torch::Tensor warped = sup.warped0.index({matches.b_ids, matches.i_ids});  // [M, 2]
  const torch::Tensor p1 = CellToPixel(matches.j_ids, grid1, stride).to(torch::kFloat64);
  return (warped - p1) / radius_px;
}

CoarseMatches TrainingFineMatches(const CoarseMatches& predicted, const CoarseMatches& truth,
                                  int64_t batch, int64_t tokens0, int64_t tokens1,
                                  double coarse_percent, int64_t pad_min) {
  const auto n_train = static_cast<int64_t>(coarse_percent * batch * std::min(tokens0, tokens1));
  const int64_t n_pred = predicted.size();
  const int64_t keep = std::max<int64_t>(0, std::min(n_pred, n_train - pad_min));
  torch::Tensor pick_pred = torch::arange(n_pred, torch::kLong);
  if (keep < n_pred) pick_pred = torch::randint(n_pred, {keep}, torch::kLong);
  CoarseMatches out;
  std::vector<torch::Tensor> b{predicted.b_ids.index({pick_pred})};
  std::vector<torch::Tensor> i{predicted.i_ids.index({pick_pred})};
  std::vector<torch::Tensor> j{predicted.j_ids.index({pick_pred})};
  std::vector<torch::Tensor> c{predicted.mconf.index({pick_pred}).detach().to(torch::kFloat32)};
  if (truth.size() > 0) {
    const int64_t pads = std::max(n_train - keep, pad_min);
    const torch::Tensor pick = torch::randint(truth.size(), {pads}, torch::kLong);
    b.push_back(truth.b_ids.index({pick}));
    i.push_back(truth.i_ids.index({pick}));
    j.push_back(truth.j_ids.index({pick}));
    c.push_back(torch::zeros({pads}));
  }
  out.b_ids = torch::cat(b);
  out.i_ids = torch::cat(i);
  out.j_ids = torch::cat(j);
  out.mconf = torch::cat(c);
  return out;
}

}  // namespace loflat
