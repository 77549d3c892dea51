#include "colmap/match_preflight.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <sstream>

namespace loflat {
namespace {

// A matcher whose model input is the image scaled to longer side min(resize, 2 x its own),
// rounded down to multiples of 8, and refused below 64 pixels.
class FakeBackend : public MatchingBackend {
 public:
  explicit FakeBackend(int resize) : resize_(resize) {}
  PairMatchSource& source() override { throw std::logic_error("not used"); }
  cv::Size ModelSize(const cv::Size& original) const override {
    return ModelSizeAt(original, resize_);
  }
  cv::Size ModelSizeAt(const cv::Size& original, int resize) const override {
    const int longer = std::max(original.width, original.height);
    const int side = std::min(resize, 2 * longer);
    const double scale = static_cast<double>(side) / longer;
    const cv::Size input(static_cast<int>(original.width * scale) / 8 * 8,
                         static_cast<int>(original.height * scale) / 8 * 8);
    if (std::min(input.width, input.height) < 64) {
      throw std::invalid_argument("model input " + std::to_string(input.width) + "x" +
                                  std::to_string(input.height) + " is below 64");
    }
    return input;
  }
  PairMemoryModel MemoryModel() const override {
    PairMemoryModel model;
    model.weight_bytes = 40 << 20;
    return model;
  }
  void DeclareImageSizes(const std::vector<cv::Size>&) override {}
  void SetImagePaths(std::vector<std::string>) override {}

 private:
  int resize_;
};

const NamedImageSizes kSizes = {
    {"wide.jpg", {1600, 800}}, {"tall.jpg", {600, 1200}}, {"small.jpg", {100, 80}}};

TEST(MatchPreflight, MemoryIsThePeakOfTheLargestGridPlusTheCappedCache) {
  const FakeBackend matcher(800);
  const PairMemoryModel model = matcher.MemoryModel();
  // Model inputs at 800: 800x400, 400x800, 200x160 (the small image upscaled 2x); grid 100 x 100.
  const int64_t features = EstimateFeatureBytes(model, 50, 100) +
                           EstimateFeatureBytes(model, 100, 50) +
                           EstimateFeatureBytes(model, 20, 25);
  const int64_t peak = EstimatePairPeakBytes(model, 100, 100);
  MemoryNeed need = EstimateRunMemory(kSizes, matcher, model, 800, int64_t{1} << 40);
  EXPECT_EQ(need.bytes, peak + features);
  EXPECT_EQ(need.image, "wide.jpg");  // the first of the two largest inputs
  EXPECT_EQ(need.model_size, cv::Size(800, 400));
  need = EstimateRunMemory(kSizes, matcher, model, 800, 1000);
  EXPECT_EQ(need.bytes, peak + 1000);
  // At 400: 400x200, 200x400, 200x160 -> grid 50 x 50.
  need = EstimateRunMemory(kSizes, matcher, model, 400, 0);
  EXPECT_EQ(need.bytes, EstimatePairPeakBytes(model, 50, 50));
  EXPECT_EQ(need.model_size, cv::Size(400, 200));
}

TEST(MatchPreflight, BudgetRefusalNamesTheImageAndAFittingResize) {
  const FakeBackend matcher(800);
  const PairMemoryModel model = matcher.MemoryModel();
  const int64_t at_800 = EstimateRunMemory(kSizes, matcher, model, 800, 0).bytes;
  const int64_t at_400 = EstimateRunMemory(kSizes, matcher, model, 400, 0).bytes;
  ASSERT_LT(at_400, at_800);
  std::ostringstream log;
  EXPECT_NO_THROW(CheckMemoryBudget(kSizes, matcher, 800, 0, at_800, log));
  EXPECT_NE(log.str().find("estimated peak memory " + FormatBytes(at_800) +
                           " (largest model input 800x400, 'wide.jpg')"),
            std::string::npos)
      << log.str();
  const int expected = LargestFittingResize(
      [&](int resize) { return EstimateRunMemory(kSizes, matcher, model, resize, 0).bytes; }, 800,
      at_400);
  EXPECT_GE(expected, 400);
  EXPECT_LT(expected, 800);
  try {
    CheckMemoryBudget(kSizes, matcher, 800, 0, at_400, log);
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("matching image 'wide.jpg' at 800x400"), std::string::npos) << what;
    EXPECT_NE(what.find("--resize " + std::to_string(expected) + " would fit"), std::string::npos)
        << what;
    EXPECT_NE(what.find("Nothing was written"), std::string::npos) << what;
  }
  // Below every resize the small image is refused by the model: nothing fits.
  try {
    CheckMemoryBudget(kSizes, matcher, 800, 0, 1, log);
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("no --resize fits"), std::string::npos) << e.what();
  }
}

TEST(MatchPreflight, TooSmallImagesAreNamed) {
  EXPECT_NO_THROW(CheckModelSizes(kSizes, FakeBackend(800)));
  const NamedImageSizes sizes = {
      {"ok.jpg", {640, 480}}, {"strip.jpg", {640, 1}}, {"dot.jpg", {1, 1}}};
  try {
    CheckModelSizes(sizes, FakeBackend(640));
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    const std::string what = e.what();
    EXPECT_EQ(what.rfind("2 image(s) too small for the model; image 'strip.jpg': model input", 0),
              0u)
        << what;
    EXPECT_NE(what.find("; image 'dot.jpg': "), std::string::npos) << what;
    EXPECT_EQ(what.find("ok.jpg"), std::string::npos) << what;
    EXPECT_NE(what.find(". Nothing was written"), std::string::npos) << what;
  }
}

}  // namespace
}  // namespace loflat
