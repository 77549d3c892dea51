// Inference on image pairs: preprocessing, backbone features once per image, padding of a pair
// to one coarse grid with masks, matching, and matches in original-image pixels.
#pragma once

#include <opencv2/core.hpp>
#include <vector>

#include "common/point_match.h"
#include "inference/image_preprocess.h"
#include "inference/inference_optimization.h"
#include "inference/match_refinement.h"
#include "inference/matching_network.h"
#include "model/loflat_model.h"

namespace loflat {

// Backbone output of one image, reusable across all the pairs it takes part in.
struct ImageFeatures {
  BackboneFeatures maps;  // batch of 1
  ImageTransform transform;
  cv::Mat image;  // the model input, CV_32F in [0, 1]: what the match refinement correlates
  // Fast path: the coarse tokens through the transformer's leading self layers
  // (InferenceModel::ImageTokens), from which every pair of this image continues.
  torch::Tensor coarse_tokens;
};

// Memory that one image's features hold (what a feature cache budgets).
int64_t FeatureBytes(const ImageFeatures& features);

struct PairMatcherOptions {
  int resize_longer_side = 640;  // <= 0 keeps the image size
  double threshold = -1.0;       // coarse confidence threshold; < 0 keeps the model's
  // Inference fast path (inference_optimization.h): folded BatchNorm, fused products, streamed
  // matching; same matches as the model's own forward to float32 rounding. Used for float32
  // models only; false runs the trainable model's forward.
  bool fast_path = true;
  // bf16 products on CPUs with AVX512-BF16 (kAuto; LOFLAT_PRECISION=fp32 turns it off).
  Precision precision = Precision::kAuto;
  // Installs the caching CPU allocator (cpu_allocator.h) for the whole process.
  bool caching_allocator = true;
  // Photometric sub-pixel refinement of the image-1 ends (match_refinement.h).
  bool refine_matches = true;
  MatchRefinementOptions refinement;
};

// Zero-pads features to `grid` (coarse cells; the fine map to 4x that) and returns the mask of
// valid coarse cells, [1, Hc, Wc] bool.
std::pair<BackboneFeatures, torch::Tensor> PadFeatures(const BackboneFeatures& features,
                                                       GridSize grid);

class PairMatcher {
 public:
  PairMatcher(LoflatModel model, PairMatcherOptions options);

  // quarter_turns: the model sees the image turned clockwise by that many 90 degrees; matches
  // still come in the image's own pixels.
  ImageFeatures Extract(const cv::Mat& image, const std::string& name = "image",
                        int quarter_turns = 0);
  std::vector<PointMatch> Match(const ImageFeatures& a, const ImageFeatures& b);
  // What the refinement did in the last Match (all zero when it is off).
  const MatchRefinementStats& last_refinement() const { return last_refinement_; }
  std::vector<PointMatch> Match(const cv::Mat& a, const cv::Mat& b);

  LoflatModel& model() { return model_; }
  const PairMatcherOptions& options() const { return options_; }
  // The network that matches: the fast path, or the model's own forward.
  const MatchingNetwork& network() const { return *network_; }
  // The fast path in use, or null (reference path).
  const InferenceModel* fast_path() const {
    return dynamic_cast<const InferenceModel*>(network_.get());
  }
  // The fast path snapshots the weights when built: call after changing them.
  void RefreshFastPath();

 private:
  // Image-1 ends [M, 2] float64 (model pixels) after RefineMatches; sets last_refinement_.
  torch::Tensor RefineImageOneEnds(const cv::Mat& image0, const cv::Mat& image1,
                                   const torch::Tensor& ends0, const torch::Tensor& ends1);

  LoflatModel model_;
  PairMatcherOptions options_;
  std::unique_ptr<MatchingNetwork> network_;
  MatchRefinementStats last_refinement_;
};

}  // namespace loflat
