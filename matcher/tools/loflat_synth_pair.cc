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

#include "matcher/homography_pair.h"
#include "matcher/procedural_texture.h"

namespace loflat {
namespace {

constexpr const char* kUsage =
    "usage: loflat_synth_pair OUTDIR [--size WxH] [--seed N] [--source IMAGE]\n"
    "\n"
    "Writes OUTDIR/image0.png, OUTDIR/image1.png (8-bit grey) and OUTDIR/H_0to1.txt (3 rows\n"
    "of 3 numbers, x1 ~ H x0 in pixel-centre coordinates). OUTDIR is created if missing.\n"
    "\n"
    "  --size WxH      output size of both images (default 640x480)\n"
    "  --seed N        seed for the texture and the homography, 0..4294967295 (default 0)\n"
    "  --source IMAGE  warp this image instead of a procedural texture; image0 is its centred\n"
    "                  crop (it is enlarged first if smaller than the output)\n"
    "  --help          print this help\n";

constexpr int kMaxSide = 16384;

// Bad command line: reported with the usage text and exit code 2.
class UsageError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

struct Options {
  std::filesystem::path out_dir;
  cv::Size size{640, 480};
  uint32_t seed = 0;
  std::string source;
  bool help = false;
};

// Parses a decimal integer made of digits only (no sign, no spaces), at most `max`.
bool ParseUnsigned(const std::string& text, uint64_t max, uint64_t* value) {
  if (text.empty() || text.size() > 10) return false;
  uint64_t v = 0;
  for (const char c : text) {
    if (c < '0' || c > '9') return false;
    v = v * 10 + static_cast<uint64_t>(c - '0');
  }
  if (v > max) return false;
  *value = v;
  return true;
}

cv::Size ParseSize(const std::string& text) {
  const size_t x = text.find('x');
  uint64_t w = 0, h = 0;
  if (x == std::string::npos || !ParseUnsigned(text.substr(0, x), kMaxSide, &w) ||
      !ParseUnsigned(text.substr(x + 1), kMaxSide, &h) || w == 0 || h == 0) {
    throw UsageError("--size expects WxH with 1 <= W, H <= " + std::to_string(kMaxSide) +
                     ", got '" + text + "'");
  }
  return cv::Size(static_cast<int>(w), static_cast<int>(h));
}

uint32_t ParseSeed(const std::string& text) {
  uint64_t seed = 0;
  if (!ParseUnsigned(text, 0xFFFFFFFFull, &seed)) {
    throw UsageError("--seed expects an integer in 0..4294967295, got '" + text + "'");
  }
  return static_cast<uint32_t>(seed);
}

Options ParseArgs(int argc, char** argv) {
  Options options;
  bool have_out_dir = false;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--help" || arg == "-h") {
      options.help = true;
      return options;
    }
    const auto value = [&]() -> std::string {
      if (i + 1 >= argc) throw UsageError(arg + " needs a value");
      return argv[++i];
    };
    if (arg == "--size") {
      options.size = ParseSize(value());
    } else if (arg == "--seed") {
      options.seed = ParseSeed(value());
    } else if (arg == "--source") {
      options.source = value();
      if (options.source.empty()) throw UsageError("--source needs a non-empty path");
    } else if (arg.size() > 1 && arg[0] == '-') {
      throw UsageError("unknown option '" + arg + "'");
    } else if (have_out_dir) {
      throw UsageError("unexpected extra argument '" + arg + "' (OUTDIR is already '" +
                       options.out_dir.string() + "')");
    } else if (arg.empty()) {
      throw UsageError("OUTDIR must not be empty");
    } else {
      options.out_dir = arg;
      have_out_dir = true;
    }
  }
  if (!have_out_dir) throw UsageError("missing OUTDIR");
  return options;
}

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
  loflat::Options options;
  try {
    options = loflat::ParseArgs(argc, argv);
  } catch (const loflat::UsageError& e) {
    std::cerr << "loflat_synth_pair: " << e.what() << "\n\n" << loflat::kUsage;
    return 2;
  }
  if (options.help) {
    std::cout << loflat::kUsage;
    return 0;
  }
  try {
    loflat::Run(options);
  } catch (const std::exception& e) {
    std::cerr << "loflat_synth_pair: error: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
