// loflat_match IMG_A IMG_B: LoFLAT matches between two images, as text and as a picture.
#include <chrono>
#include <cstdio>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <limits>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "common/command_line.h"
#include "common/image_files.h"
#include "common/memory_budget.h"
#include "inference/match_visualization.h"
#include "inference/pair_matcher.h"
#include "inference/threads.h"
#include "inference/turn_search.h"
#include "model/io/model_loading.h"

namespace loflat {
namespace {

void WriteMatches(std::ostream& out, const std::vector<PointMatch>& matches) {
  out << std::fixed << std::setprecision(3);
  for (const auto& m : matches) {
    out << m.x0 << ' ' << m.y0 << ' ' << m.x1 << ' ' << m.y1 << ' ' << std::setprecision(5)
        << m.confidence << std::setprecision(3) << '\n';
  }
}

cv::Mat ReadColourForPicture(const std::string& path) {
  cv::Mat image = cv::imread(path, cv::IMREAD_COLOR);
  if (image.empty()) throw std::runtime_error("image '" + path + "' cannot be decoded");
  return image;
}

// Refuses a pair whose estimated peak memory exceeds the budget, naming the image that sets the
// coarse grid and the --resize that would fit. `any_turn_of_b`: b may be matched turned by 90
// degrees (PairMemoryModel::any_quarter_turn).
void CheckMemoryBudget(PairMatcher& matcher, const cv::Mat& a, const std::string& name_a,
                       const cv::Mat& b, const std::string& name_b, bool any_turn_of_b,
                       int64_t budget) {
  int64_t weight_bytes = 0;
  for (const torch::Tensor& p : matcher.model()->parameters()) {
    weight_bytes += p.numel() * static_cast<int64_t>(sizeof(float));
  }
  PairMemoryModel model = MemoryModelOf(matcher.model()->config(), weight_bytes,
                                        matcher.fast_path() != nullptr, torch::get_num_threads());
  model.any_quarter_turn = any_turn_of_b;
  const auto bytes_at = [&](int resize) {
    try {
      const cv::Size sa = ModelInputSize(a.size(), resize), sb = ModelInputSize(b.size(), resize);
      return EstimatePairPeakBytes(model, std::max(sa.height, sb.height) / 8,
                                   std::max(sa.width, sb.width) / 8);
    } catch (const std::invalid_argument&) {  // an image too small at this size
      return std::numeric_limits<int64_t>::max();
    }
  };
  const int resize = matcher.options().resize_longer_side;
  ModelInputSize(a.size(), resize);  // an image too small for the model is refused as such
  ModelInputSize(b.size(), resize);
  const int64_t need = bytes_at(resize);
  if (need <= budget) return;
  const cv::Size sa = ModelInputSize(a.size(), resize), sb = ModelInputSize(b.size(), resize);
  const bool a_larger = sa.area() >= sb.area();
  const cv::Size larger = a_larger ? sa : sb;
  const int longest = std::max({a.cols, a.rows, b.cols, b.rows});
  const int fits = LargestFittingResize(bytes_at, resize > 0 ? resize : longest, budget);
  throw std::runtime_error(
      "matching image '" + (a_larger ? name_a : name_b) + "' at " + std::to_string(larger.width) +
      "x" + std::to_string(larger.height) + " would need about " + FormatBytes(need) +
      " (estimated pair peak), over the budget of " + FormatBytes(budget) + " (--max_memory_mb); " +
      (fits > 0 ? "--resize " + std::to_string(fits) + " would fit"
                : std::string("no --resize fits")));
}

int Run(const CommandLine& cl) {
  if (cl.positional().size() != 2) throw UsageError("expected two images, IMG_A and IMG_B");
  const std::string path_a = cl.positional()[0], path_b = cl.positional()[1];
  const int threads = ConfigureTorchThreads(cl.GetInt("threads", 0, 0, 1024));
  PairMatcherOptions options;
  options.resize_longer_side = cl.GetInt("resize", 640, 0, 8192);
  options.threshold = cl.GetDouble("threshold", -1.0, 0.0, 1.0);
  options.refine_matches = !cl.Has("no_refine");

  const int64_t budget = cl.Has("max_memory_mb")
                             ? int64_t{cl.GetInt("max_memory_mb", 0, 64, 1 << 30)} << 20
                             : DefaultMemoryBudgetBytes();

  // Read both images before loading the model, so that a bad path fails fast.
  CheckImageDataComplete(path_a);
  CheckImageDataComplete(path_b);
  const cv::Mat image_a = ReadGreyImage(path_a), image_b = ReadGreyImage(path_b);
  LoadedModel loaded = LoadModel(cl.Get("weights"), cl.Get("config"));
  if (loaded.weights_path.empty()) {
    std::cerr << "loflat_match: warning: no trained weights given or shipped (models/DEFAULT); "
                 "using randomly initialised '"
              << loaded.model->config().name << "' weights: the matches are not meaningful\n";
  }
  PairMatcher matcher(loaded.model, options);
  const bool turn_search = cl.Has("turn_search");
  CheckMemoryBudget(matcher, image_a, path_a, image_b, path_b, turn_search, budget);

  const auto start = std::chrono::steady_clock::now();
  const ImageFeatures features_a = matcher.Extract(image_a, path_a);
  std::vector<PointMatch> matches;
  if (turn_search) {
    std::map<int, ImageFeatures> turned;
    const TurnSearchResult search =
        MatchOverQuarterTurns(matcher, features_a, [&](int turns) -> const ImageFeatures& {
          return turned.try_emplace(turns, matcher.Extract(image_b, path_b, turns)).first->second;
        });
    std::cerr << "loflat_match: turn search: " << path_b << " matched turned by "
              << 90 * search.quarter_turns << " degrees clockwise (matches per turn:";
    for (const int count : search.match_counts) {
      std::cerr << ' ' << (count < 0 ? std::string("-") : std::to_string(count));
    }
    std::cerr << ")\n";
    matches = search.matches;
  } else {
    matches = matcher.Match(features_a, matcher.Extract(image_b, path_b));
  }
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();

  if (cl.Has("out")) {
    std::ofstream out(cl.Get("out"));
    if (!out) throw std::runtime_error("cannot write matches to '" + cl.Get("out") + "'");
    WriteMatches(out, matches);
    if (!out.flush()) throw std::runtime_error("failed writing '" + cl.Get("out") + "'");
  } else {
    WriteMatches(std::cout, matches);
  }
  if (cl.Has("viz")) {
    std::ostringstream caption;
    caption << matches.size() << " matches  |  " << loaded.model->config().name << "  |  "
            << (loaded.weights_path.empty() ? "random weights" : loaded.weights_path);
    const cv::Mat picture = DrawMatches(ReadColourForPicture(path_a), ReadColourForPicture(path_b),
                                        matches, caption.str());
    if (!cv::imwrite(cl.Get("viz"), picture)) {
      throw std::runtime_error("cannot write picture '" + cl.Get("viz") + "'");
    }
  }
  std::cerr << "loflat_match: " << matches.size() << " matches in " << std::fixed
            << std::setprecision(2) << seconds << " s (" << loaded.model->config().name << ", "
            << threads << " threads)\n";
  if (options.refine_matches) {
    std::cerr << "loflat_match: refinement: " << DescribeMatchRefinement(matcher.last_refinement())
              << '\n';
  }
  return 0;
}

}  // namespace
}  // namespace loflat

int main(int argc, char** argv) {
  using loflat::OptionSpec;
  loflat::CommandLine cl(
      "loflat_match", "IMG_A IMG_B [options]",
      {OptionSpec{"weights", "PATH", "weights file (default: the shipped models/DEFAULT)"},
       OptionSpec{"config", "NAME",
                  "model preset: loflat, loflat-s, loftr (default: from weights)"},
       OptionSpec{"resize", "N", "resize so the longer side is N px, 0 keeps (default 640)"},
       OptionSpec{"threshold", "T", "coarse confidence threshold in [0, 1] (default: model's)"},
       OptionSpec{"out", "FILE", "write 'x_a y_a x_b y_b confidence' lines here (default stdout)"},
       OptionSpec{"viz", "FILE.png", "write a side-by-side picture of the matches"},
       OptionSpec{"no_refine", "", "keep the fine stage's positions (no photometric refinement)"},
       OptionSpec{"turn_search", "",
                  "also match IMG_B turned by 90, 180 and 270 degrees when it matches poorly, and "
                  "keep the best turn (matches stay in IMG_B's own pixels)"},
       OptionSpec{"threads", "N", "intra-op threads (default: all cores)"},
       OptionSpec{"max_memory_mb", "MB",
                  "refuse a pair whose estimated peak exceeds this (default: 75% of memory)"}});
  return loflat::RunTool("loflat_match", cl, [&] {
    cl.Parse(argc, argv);
    if (cl.help_requested()) {
      std::cout << cl.Usage();
      return 0;
    }
    return loflat::Run(cl);
  });
}
