// loflat_training_examples: pictures of the training data, one row of pairs per source
// (homographic pairs and each synthetic scene kind), with ground-truth correspondences drawn
// from the exact geometry the supervision uses.
//
//   loflat_training_examples --data DIR --out FILE.png [--size WxH] [--pairs N] [--seed S]
//                            [--split train|validation] [--defaults]
//
// Exit codes: 0 success, 1 runtime error, 2 bad command line.
#include <iostream>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "common/command_line.h"
#include "training/homography_dataset.h"
#include "training/scene_dataset.h"
#include "training/supervision.h"

namespace loflat {
namespace {

// image0 | image1 side by side, with up to `lines` correspondences sampled on a grid of
// image 0 and warped by `geometry` (points without a match are skipped).
cv::Mat DrawPair(const cv::Mat& image0, const cv::Mat& image1, const PairGeometry& geometry,
                 int lines, uint32_t seed) {
  cv::Mat canvas(image0.rows, image0.cols + image1.cols + 4, CV_8UC3, cv::Scalar(255, 255, 255));
  cv::cvtColor(image0, canvas(cv::Rect(0, 0, image0.cols, image0.rows)), cv::COLOR_GRAY2BGR);
  cv::cvtColor(image1, canvas(cv::Rect(image0.cols + 4, 0, image1.cols, image1.rows)),
               cv::COLOR_GRAY2BGR);
  std::mt19937 rng(seed);
  const int candidates = lines * 8;
  torch::Tensor p0 = torch::empty({candidates, 2}, torch::kFloat64);
  for (int i = 0; i < candidates; ++i) {
    p0[i][0] = static_cast<double>(rng() % image0.cols);
    p0[i][1] = static_cast<double>(rng() % image0.rows);
  }
  const torch::Tensor p1 = geometry.Warp0To1(p0);
  int drawn = 0;
  for (int i = 0; i < candidates && drawn < lines; ++i) {
    const double x1 = p1[i][0].item<double>(), y1 = p1[i][1].item<double>();
    if (!std::isfinite(x1) || !std::isfinite(y1)) continue;
    const cv::Point a(cvRound(p0[i][0].item<double>()), cvRound(p0[i][1].item<double>()));
    const cv::Point b(cvRound(x1) + image0.cols + 4, cvRound(y1));
    const cv::Scalar colour((37 * drawn) % 255, (91 * drawn + 80) % 255, 255 - (53 * drawn) % 255);
    cv::line(canvas, a, b, colour, 1, cv::LINE_AA);
    cv::circle(canvas, a, 2, colour, -1, cv::LINE_AA);
    cv::circle(canvas, b, 2, colour, -1, cv::LINE_AA);
    ++drawn;
  }
  return canvas;
}

cv::Mat Labelled(const cv::Mat& row, const std::string& label) {
  cv::Mat out(row.rows + 22, row.cols, CV_8UC3, cv::Scalar(255, 255, 255));
  row.copyTo(out(cv::Rect(0, 22, row.cols, row.rows)));
  cv::putText(out, label, {4, 16}, cv::FONT_HERSHEY_SIMPLEX, 0.55, cv::Scalar(0, 0, 0), 1,
              cv::LINE_AA);
  return out;
}

}  // namespace
}  // namespace loflat

int main(int argc, char** argv) {
  using loflat::OptionSpec;
  loflat::CommandLine cl(
      "loflat_training_examples", "--data DIR --out FILE.png [options]",
      {OptionSpec{"data", "DIR", "the training photographs (e.g. ../shared/data/textures)"},
       OptionSpec{"out", "FILE", "the picture to write (PNG)"},
       OptionSpec{"size", "WxH", "pair size (default 320x240)"},
       OptionSpec{"pairs", "N", "pairs per source (default 3)"},
       OptionSpec{"seed", "N", "data seed (default 1)"},
       OptionSpec{"split", "NAME", "train or validation (default validation)"},
       OptionSpec{"defaults", "", "the default options instead of the hard cases"}});
  return loflat::RunTool("loflat_training_examples", cl, [&] {
    cl.Parse(argc, argv);
    if (cl.help_requested()) {
      std::cout << cl.Usage();
      return 0;
    }
    if (!cl.Has("data") || !cl.Has("out"))
      throw loflat::UsageError("--data and --out are required");
    const auto [w, h] = cl.GetSize("size", {320, 240}, 64, 2048, 8);
    const cv::Size size(w, h);
    const int pairs = cl.GetInt("pairs", 3, 1, 20);
    const uint64_t seed = static_cast<uint64_t>(cl.GetInt("seed", 1, 0, 2147483647));
    const std::string split_name = cl.Get("split", "validation");
    if (split_name != "train" && split_name != "validation")
      throw loflat::UsageError("--split must be train or validation");
    const loflat::DataSplit split =
        split_name == "train" ? loflat::DataSplit::kTrain : loflat::DataSplit::kValidation;
    const bool defaults = cl.Has("defaults");
    std::vector<cv::Mat> rows;
    const auto add_row = [&](const std::string& label, const std::vector<cv::Mat>& images) {
      cv::Mat row;
      cv::hconcat(images, row);
      rows.push_back(loflat::Labelled(row, label));
    };
    {
      const loflat::HomographyDataset data(cl.Get("data"), split,
                                           defaults ? loflat::DefaultTrainingDataOptions(size)
                                                    : loflat::HardTrainingDataOptions(size));
      std::vector<cv::Mat> images;
      for (int i = 0; i < pairs; ++i) {
        const loflat::HomographySample s = data.Sample(seed, i);
        const loflat::HomographyGeometry g(s.H_0to1, s.image0.size(), s.image1.size());
        images.push_back(loflat::DrawPair(s.image0, s.image1, g, 24, i));
        std::cerr << "homography " << i + 1 << '/' << pairs << '\n';
      }
      add_row("homography", images);
    }
    for (const loflat::SceneKind kind : loflat::kSceneKinds) {
      const loflat::SceneDatasetOptions options =
          defaults ? [&] {
            loflat::SceneDatasetOptions o = loflat::DefaultSceneDataOptions(size);
            o.kind = kind;
            return o;
          }()
                   : loflat::HardSceneDataOptions(kind, size);
      const loflat::SceneDataset data(cl.Get("data"), split, options);
      std::vector<cv::Mat> images;
      for (int i = 0; i < pairs; ++i) {
        const loflat::SceneSample s = data.Sample(seed, i);
        const loflat::DepthGeometry g = loflat::GeometryOf(s);
        images.push_back(loflat::DrawPair(s.image0, s.image1, g, 24, i));
        std::cerr << loflat::SceneKindName(kind) << ' ' << i + 1 << '/' << pairs << " (overlap "
                  << s.overlap << ")\n";
      }
      add_row(loflat::SceneKindName(kind), images);
    }
    cv::Mat picture;
    cv::vconcat(rows, picture);
    if (!cv::imwrite(cl.Get("out"), picture))
      throw std::runtime_error("cannot write '" + cl.Get("out") + "'");
    std::cout << "wrote " << cl.Get("out") << " (" << picture.cols << 'x' << picture.rows << ")\n";
    return 0;
  });
}
