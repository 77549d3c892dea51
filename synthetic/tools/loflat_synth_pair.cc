// loflat_synth_pair: writes a synthetic image pair related by a known homography, for checking
// a matcher end to end without a dataset.
//
//   loflat_synth_pair OUTDIR [--size WxH] [--seed N] [--source IMAGE]
//
// Writes OUTDIR/image0.png, OUTDIR/image1.png and OUTDIR/H_0to1.txt (x1 ~ H x0, pixel-centre
// coordinates). Exit codes: 0 success, 1 runtime error, 2 bad command line.
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <random>
#include <stdexcept>
#include <string>
#include <system_error>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "common/command_line.h"
#include "synthetic/homography_pair.h"
#include "synthetic/procedural_texture.h"

namespace loflat {
namespace {

struct Options {
  std::filesystem::path out_dir;
  cv::Size size{640, 480};
  uint32_t seed = 0;
  std::string source;
};

// Mild enough for a LoFTR-style matcher (not rotation invariant) to solve.
HomographySampling MildSampling() {
  HomographySampling sampling;
  sampling.min_scale = 0.7;
  sampling.max_scale = 1.4;
  sampling.max_rotation_deg = 25.0;
  sampling.max_tilt = 0.25;
  sampling.max_translation = 0.15;
  sampling.min_overlap = 0.5;
  sampling.min_valid_fraction = 0.5;
  return sampling;
}

cv::Mat LoadSource(const Options& options) {
  if (options.source.empty()) {
    // Half again the output size so image1 shows texture, not black border, near its edges.
    const cv::Size source_size(options.size.width * 3 / 2, options.size.height * 3 / 2);
    return ProceduralTexture(source_size, options.seed);
  }
  // Checked first so a missing file gets our message rather than OpenCV's decoder warning.
  if (!std::filesystem::is_regular_file(options.source)) {
    throw std::runtime_error("source image '" + options.source + "' is not a readable file");
  }
  const cv::Mat source = cv::imread(options.source, cv::IMREAD_GRAYSCALE);
  if (source.empty()) throw std::runtime_error("cannot read source image '" + options.source + "'");
  return source;
}

void WriteImage(const std::filesystem::path& path, const cv::Mat& image) {
  if (!cv::imwrite(path.string(), image)) {
    throw std::runtime_error("cannot write '" + path.string() + "'");
  }
}

void WriteHomography(const std::filesystem::path& path, const cv::Matx33d& H) {
  std::ofstream out(path);
  if (!out) throw std::runtime_error("cannot open '" + path.string() + "' for writing");
  for (int r = 0; r < 3; ++r) {
    char line[128];
    std::snprintf(line, sizeof(line), "%.17g %.17g %.17g\n", H(r, 0), H(r, 1), H(r, 2));
    out << line;
  }
  out.close();
  if (!out) throw std::runtime_error("cannot write '" + path.string() + "'");
}

void Run(const Options& options) {
  std::error_code error;
  std::filesystem::create_directories(options.out_dir, error);
  if (error || !std::filesystem::is_directory(options.out_dir)) {
    throw std::runtime_error("cannot create output directory '" + options.out_dir.string() + "'" +
                             (error ? ": " + error.message() : std::string()));
  }
  const cv::Mat source = LoadSource(options);
  std::mt19937 rng(options.seed);
  const HomographyPair pair = MakeHomographyPair(source, options.size, MildSampling(), rng);
  WriteImage(options.out_dir / "image0.png", pair.image0);
  WriteImage(options.out_dir / "image1.png", pair.image1);
  WriteHomography(options.out_dir / "H_0to1.txt", pair.H_0to1);
  std::cout << "wrote " << (options.out_dir / "image0.png").string() << ", image1.png, H_0to1.txt ("
            << options.size.width << "x" << options.size.height << ", seed " << options.seed
            << ")\n";
}

}  // namespace
}  // namespace loflat

int main(int argc, char** argv) {
  using loflat::OptionSpec;
  loflat::CommandLine cl(
      "loflat_synth_pair", "OUTDIR [options]",
      {OptionSpec{"size", "WxH", "output size of both images (default 640x480)"},
       OptionSpec{"seed", "N", "seed of the texture and the homography (default 0)"},
       OptionSpec{"source", "IMAGE", "warp this image instead of a procedural texture"}});
  return loflat::RunTool("loflat_synth_pair", cl, [&] {
    cl.Parse(argc, argv);
    if (cl.help_requested()) {
      std::cout << cl.Usage()
                << "\nWrites OUTDIR/image0.png, OUTDIR/image1.png (8-bit grey) and "
                   "OUTDIR/H_0to1.txt\n(x1 ~ H x0, pixel-centre coordinates).\n";
      return 0;
    }
    if (cl.positional().size() != 1) throw loflat::UsageError("expected one OUTDIR");
    loflat::Options options;
    options.out_dir = cl.positional()[0];
    const auto [w, h] = cl.GetSize("size", {640, 480}, 1, 16384);
    options.size = cv::Size(w, h);
    options.seed = static_cast<uint32_t>(cl.GetInt("seed", 0, 0, 2147483647));
    options.source = cl.Get("source");
    loflat::Run(options);
    return 0;
  });
}
