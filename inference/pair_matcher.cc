#include "inference/pair_matcher.h"

#include <algorithm>

#include "inference/cpu_allocator.h"

namespace loflat {

namespace F = torch::nn::functional;

int64_t FeatureBytes(const ImageFeatures& features) {
  int64_t bytes = static_cast<int64_t>(features.image.total() * features.image.elemSize());
  for (const torch::Tensor& t :
       {features.maps.coarse, features.maps.fine, features.coarse_tokens}) {
    if (t.defined()) bytes += static_cast<int64_t>(t.numel() * t.element_size());
  }
  return bytes;
}

std::pair<BackboneFeatures, torch::Tensor> PadFeatures(const BackboneFeatures& features,
                                                       GridSize grid) {
  const int64_t hc = features.coarse.size(2), wc = features.coarse.size(3);
  const int64_t ratio = ModelConfig::kCoarseStride / ModelConfig::kFineStride;
  torch::Tensor mask = torch::zeros({1, grid.height, grid.width}, torch::kBool);
  mask.slice(1, 0, hc).slice(2, 0, wc).fill_(true);
  if (hc == grid.height && wc == grid.width) return {features, mask};
  const int64_t pad_h = grid.height - hc, pad_w = grid.width - wc;
  BackboneFeatures padded{
      F::pad(features.coarse, F::PadFuncOptions({0, pad_w, 0, pad_h})),
      F::pad(features.fine, F::PadFuncOptions({0, pad_w * ratio, 0, pad_h * ratio}))};
  return {padded, mask};
}

namespace {

// An image's coarse tokens [1, h * w, C] zero-padded to `grid` as PadFeatures pads its maps.
torch::Tensor PadTokens(const torch::Tensor& tokens, const BackboneFeatures& maps, GridSize grid) {
  const int64_t h = maps.coarse.size(2), w = maps.coarse.size(3), c = tokens.size(2);
  if (h == grid.height && w == grid.width) return tokens;
  return F::pad(tokens.view({1, h, w, c}),
                F::PadFuncOptions({0, 0, 0, grid.width - w, 0, grid.height - h}))
      .reshape({1, grid.tokens(), c});
}

}  // namespace

torch::Tensor PairMatcher::RefineImageOneEnds(const cv::Mat& image0, const cv::Mat& image1,
                                              const torch::Tensor& ends0,
                                              const torch::Tensor& ends1) {
  const torch::Tensor e0 = ends0.to(torch::kFloat64).contiguous();
  const auto a0 = e0.accessor<double, 2>();
  const auto a1 = ends1.accessor<double, 2>();
  std::vector<Eigen::Vector2d> points0, points1;
  points0.reserve(static_cast<size_t>(e0.size(0)));
  points1.reserve(static_cast<size_t>(e0.size(0)));
  for (int64_t m = 0; m < e0.size(0); ++m) {
    points0.emplace_back(a0[m][0], a0[m][1]);
    points1.emplace_back(a1[m][0], a1[m][1]);
  }
  last_refinement_ = RefineMatches(image0, image1, points0, points1, options_.refinement);
  torch::Tensor refined = torch::empty_like(ends1);
  auto r = refined.accessor<double, 2>();
  for (int64_t m = 0; m < e0.size(0); ++m) r[m][0] = points1[m].x(), r[m][1] = points1[m].y();
  return refined;
}

PairMatcher::PairMatcher(LoflatModel model, PairMatcherOptions options)
    : model_(std::move(model)), options_(options) {
  if (options_.threshold >= 0.0) {
    if (options_.threshold > 1.0) throw std::invalid_argument("threshold must lie in [0, 1]");
    model_->mutable_config().matching.threshold = options_.threshold;
  }
  model_->eval();
  if (options_.refine_matches) CheckMatchRefinementOptions(options_.refinement);
  if (options_.caching_allocator) InstallCachingCpuAllocator();
  RefreshFastPath();
}

void PairMatcher::RefreshFastPath() {
  network_.reset();
  bool float32 = true;  // float64 models take the reference path
  for (const auto& p : model_->parameters())
    float32 = float32 && p.scalar_type() == torch::kFloat32;
  if (options_.fast_path && float32) {
    InferenceOptions inference;
    inference.precision = options_.precision;
    network_ = std::make_unique<InferenceModel>(*model_, inference);
  } else {
    network_ = std::make_unique<ReferenceNetwork>(model_);
  }
}

ImageFeatures PairMatcher::Extract(const cv::Mat& image, const std::string& name,
                                   int quarter_turns) {
  torch::NoGradGuard no_grad;
  const PreparedImage prepared =
      PrepareImage(image, options_.resize_longer_side, name, quarter_turns);
  ImageFeatures features{network_->ExtractFeatures(prepared.image), prepared.transform, cv::Mat(),
                         torch::Tensor()};
  features.coarse_tokens = network_->ImageTokens(features.maps.coarse);
  if (options_.refine_matches) {
    features.image =
        cv::Mat(static_cast<int>(prepared.image.size(2)), static_cast<int>(prepared.image.size(3)),
                CV_32F, prepared.image.data_ptr<float>())
            .clone();
  }
  return features;
}

std::vector<PointMatch> PairMatcher::Match(const ImageFeatures& a, const ImageFeatures& b) {
  torch::NoGradGuard no_grad;
  // One common grid, so that focused attention's DWConv adds at identical grid positions.
  const GridSize grid{std::max(a.maps.coarse.size(2), b.maps.coarse.size(2)),
                      std::max(a.maps.coarse.size(3), b.maps.coarse.size(3))};
  const auto [feats0, mask0] = PadFeatures(a.maps, grid);
  const auto [feats1, mask1] = PadFeatures(b.maps, grid);
  const bool tokens = a.coarse_tokens.defined() && b.coarse_tokens.defined();
  const MatchOutput out =
      network_->MatchPair(feats0, feats1, mask0, mask1,
                          tokens ? PadTokens(a.coarse_tokens, a.maps, grid) : torch::Tensor(),
                          tokens ? PadTokens(b.coarse_tokens, b.maps, grid) : torch::Tensor());

  torch::Tensor model1 = out.mkpts1_f.to(torch::kFloat64).contiguous();
  last_refinement_ = {};
  if (options_.refine_matches) {
    if (a.image.empty() || b.image.empty()) {
      throw std::invalid_argument("PairMatcher::Match: features without their image (refinement)");
    }
    model1 = RefineImageOneEnds(a.image, b.image, out.mkpts0_f, model1);
  }
  const torch::Tensor p0 = a.transform.ToOriginal(out.mkpts0_f.to(torch::kFloat64)).contiguous();
  const torch::Tensor p1 = b.transform.ToOriginal(model1).contiguous();
  const torch::Tensor conf = out.coarse.mconf.to(torch::kFloat64).contiguous();
  const auto pa = p0.accessor<double, 2>();
  const auto pb = p1.accessor<double, 2>();
  const auto c = conf.accessor<double, 1>();
  std::vector<PointMatch> matches;
  matches.reserve(static_cast<size_t>(p0.size(0)));
  for (int64_t m = 0; m < p0.size(0); ++m) {
    matches.push_back({static_cast<float>(pa[m][0]), static_cast<float>(pa[m][1]),
                       static_cast<float>(pb[m][0]), static_cast<float>(pb[m][1]),
                       static_cast<float>(c[m])});
  }
  return matches;
}

std::vector<PointMatch> PairMatcher::Match(const cv::Mat& a, const cv::Mat& b) {
  return Match(Extract(a, "image 0"), Extract(b, "image 1"));
}

}  // namespace loflat
