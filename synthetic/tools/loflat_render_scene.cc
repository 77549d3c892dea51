// loflat_render_scene: renders a synthetic piecewise-planar scene seen by an orbit of known
// cameras, for end-to-end SfM tests and demos without external data.
//
//   loflat_render_scene OUTDIR [--views N] [--size WxH] [--seed S] [--textures DIR] ...
//
// Writes OUTDIR/images/view_XXX.png, OUTDIR/depth/view_XXX.png (16-bit, millimetres along the
// optical axis, 0 = no surface or beyond 65.535 m) and OUTDIR/gt/view_XXX.png.camera (Strecha
// format, as evaluation/scene_cameras.h reads it). Exit codes: 0 success, 1 runtime error,
// 2 bad command line.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <random>
#include <stdexcept>
#include <string>
#include <system_error>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "common/command_line.h"
#include "common/image_files.h"
#include "synthetic/object_world.h"
#include "synthetic/scene_rendering.h"

namespace loflat {
namespace {

namespace fs = std::filesystem;

struct Options {
  fs::path out_dir;
  int views = 8;
  cv::Size size{640, 480};
  uint32_t seed = 0;
  std::string textures;
  int max_textures = 64;
  double step_deg = 10;
  bool photometric = false;
  bool objects = false;  // an object ring (object_world.h) instead of the courtyard
};

// Up to `max` photographs under `dir`, chosen by the seed (all of them if fewer).
TexturePool LoadTextures(const Options& o) {
  if (o.textures.empty()) return {};
  std::error_code ec;
  if (!fs::is_directory(o.textures, ec)) {
    throw std::runtime_error("texture folder '" + o.textures + "' does not exist");
  }
  std::vector<std::string> files;
  for (const auto& entry : fs::recursive_directory_iterator(o.textures)) {
    if (entry.is_regular_file() && IsImageFile(entry.path()))
      files.push_back(entry.path().string());
  }
  if (files.empty()) throw std::runtime_error("texture folder '" + o.textures + "' holds no image");
  std::sort(files.begin(), files.end());
  std::mt19937 rng(o.seed);
  for (size_t i = files.size(); i > 1; --i) std::swap(files[i - 1], files[rng() % i]);
  files.resize(std::min(files.size(), static_cast<size_t>(o.max_textures)));
  return LoadTexturePool(files, /*grey=*/false);
}

void CreateDirectory(const fs::path& dir) {
  std::error_code error;
  fs::create_directories(dir, error);
  if (error || !fs::is_directory(dir)) {
    throw std::runtime_error("cannot create output directory '" + dir.string() + "'" +
                             (error ? ": " + error.message() : std::string()));
  }
}

void WriteImage(const fs::path& path, const cv::Mat& image) {
  if (!cv::imwrite(path.string(), image))
    throw std::runtime_error("cannot write '" + path.string() + "'");
}

// Strecha `.camera`: K (row-major), 3 distortion zeros, R camera-to-world, centre C, w h.
void WriteStrechaCamera(const fs::path& path, const SceneCameraModel& c) {
  std::ofstream out(path);
  if (!out) throw std::runtime_error("cannot open '" + path.string() + "' for writing");
  char line[256];
  const auto row = [&](double a, double b, double d) {
    std::snprintf(line, sizeof(line), "%.17g %.17g %.17g\n", a, b, d);
    out << line;
  };
  for (int r = 0; r < 3; ++r) row(c.K(r, 0), c.K(r, 1), c.K(r, 2));
  out << "0 0 0\n";
  const cv::Matx33d Rcw = c.R.t();
  for (int r = 0; r < 3; ++r) row(Rcw(r, 0), Rcw(r, 1), Rcw(r, 2));
  const cv::Vec3d C = c.Centre();
  row(C[0], C[1], C[2]);
  out << c.size.width << ' ' << c.size.height << '\n';
  out.close();
  if (!out) throw std::runtime_error("cannot write '" + path.string() + "'");
}

cv::Mat DepthMillimetres(const cv::Mat& depth) {
  cv::Mat mm(depth.size(), CV_16U);
  for (int y = 0; y < depth.rows; ++y) {
    for (int x = 0; x < depth.cols; ++x) {
      const double v = std::round(depth.at<float>(y, x) * 1000.0);
      mm.at<uint16_t>(y, x) = v > 0 && v <= 65535 ? static_cast<uint16_t>(v) : 0;
    }
  }
  return mm;
}

PlanarWorld Courtyard(const Options& o, const TexturePool& pool) {
  WorldOptions world_options;
  world_options.box_radius = 4.5;  // keeps the boxes inside the orbit
  return PlanarWorld::Random(o.seed, world_options, pool);
}

// The object cluster, with the orbit set to a ring 3.5 cluster radii out at eye height, looking
// at the cluster's middle.
PlanarWorld ObjectRing(const Options& o, const TexturePool& pool, OrbitOptions& orbit) {
  ObjectWorldOptions options;
  options.grey = false;
  ObjectWorld scene = RandomObjectWorld(o.seed, options, pool);
  orbit.radius = 3.5 * scene.cluster_radius;
  orbit.height = 1.5;
  orbit.target = {0, 0, 0.3};
  orbit.focal_factor = 0.9;
  return std::move(scene.world);
}

void Run(const Options& o) {
  const TexturePool pool = LoadTextures(o);
  OrbitOptions orbit;
  orbit.views = o.views;
  orbit.size = o.size;
  orbit.step_deg = o.step_deg;
  orbit.start_deg = (o.seed % 360);
  const PlanarWorld world = o.objects ? ObjectRing(o, pool, orbit) : Courtyard(o, pool);
  const std::vector<SceneCameraModel> cameras = OrbitCameras(world, orbit);
  for (const char* sub : {"images", "depth", "gt"}) CreateDirectory(o.out_dir / sub);
  std::mt19937 rng(o.seed ^ 0x9e3779b9u);
  for (size_t i = 0; i < cameras.size(); ++i) {
    char name[32];
    std::snprintf(name, sizeof(name), "view_%03zu", i);
    const RenderedView view = world.Render(cameras[i]);
    const cv::Mat image = o.photometric ? ApplyViewPhotometric(view.image, {}, rng) : view.image;
    WriteImage(o.out_dir / "images" / (std::string(name) + ".png"), image);
    WriteImage(o.out_dir / "depth" / (std::string(name) + ".png"), DepthMillimetres(view.depth));
    WriteStrechaCamera(o.out_dir / "gt" / (std::string(name) + ".png.camera"), cameras[i]);
  }
  std::cout << "wrote " << cameras.size() << " views (" << o.size.width << "x" << o.size.height
            << ", seed " << o.seed << ", " << world.faces().size() << " faces, "
            << (pool.empty() ? "procedural textures"
                             : std::to_string(pool.photos.size()) + " photographs")
            << ") to " << o.out_dir.string() << "/{images,depth,gt}\n";
}

}  // namespace
}  // namespace loflat

int main(int argc, char** argv) {
  using loflat::OptionSpec;
  loflat::CommandLine cl(
      "loflat_render_scene", "OUTDIR [options]",
      {OptionSpec{"views", "N", "cameras on the orbit (default 8)"},
       OptionSpec{"size", "WxH", "image size (default 640x480)"},
       OptionSpec{"seed", "N", "seed of the world, its textures and the orbit start (default 0)"},
       OptionSpec{"textures", "DIR",
                  "texture faces with crops of photographs under DIR "
                  "(default: procedural textures)"},
       OptionSpec{"max_textures", "N", "photographs drawn from DIR (default 64)"},
       OptionSpec{"step", "DEG", "azimuth between consecutive views (default 10)"},
       OptionSpec{"photometric", "", "mild exposure, gamma and noise changes per view"},
       OptionSpec{"objects", "",
                  "a ring of cameras around a cluster of objects (some identical: repeated "
                  "structure) instead of the courtyard orbit"}});
  return loflat::RunTool("loflat_render_scene", cl, [&] {
    cl.Parse(argc, argv);
    if (cl.help_requested()) {
      std::cout << cl.Usage()
                << "\nWrites OUTDIR/images/view_XXX.png, OUTDIR/depth/view_XXX.png (16-bit "
                   "millimetres along the\noptical axis, 0 = none) and "
                   "OUTDIR/gt/view_XXX.png.camera (Strecha format: K, 3 zeros,\nR "
                   "camera-to-world, centre, width height). Score with\n"
                   "  loflat_eval_pairs --scene strecha:OUTDIR/images:OUTDIR/gt\n";
      return 0;
    }
    if (cl.positional().size() != 1) throw loflat::UsageError("expected one OUTDIR");
    loflat::Options o;
    o.out_dir = cl.positional()[0];
    o.views = cl.GetInt("views", o.views, 1, 36);
    const auto [w, h] = cl.GetSize("size", {640, 480}, 16, 8192);
    o.size = cv::Size(w, h);
    o.seed = static_cast<uint32_t>(cl.GetInt("seed", 0, 0, 2147483647));
    o.textures = cl.Get("textures");
    o.max_textures = cl.GetInt("max_textures", o.max_textures, 1, 100000);
    o.step_deg = cl.GetDouble("step", o.step_deg, 1.0, 45.0);
    o.objects = cl.Has("objects");
    o.photometric = cl.Has("photometric");
    if (o.views * o.step_deg > 360.0) {
      throw loflat::UsageError("--views x --step must not exceed 360 degrees");
    }
    loflat::Run(o);
    return 0;
  });
}
