// loflat_turn_images PAR_FILE OUT_DIR: a test scene of views turned by quarter turns, from a
// Middlebury scene (e.g. templeRing): every S-th image kept, every N-th of those turned
// clockwise by K x 90 degrees, and OUT_DIR/<PAR_FILE's name> with the cameras turned alike.
#include <filesystem>
#include <iostream>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "common/command_line.h"
#include "evaluation/scene_cameras.h"
#include "evaluation/turned_views.h"

namespace loflat {
namespace {

namespace fs = std::filesystem;

cv::Mat ReadImage(const std::string& path) {
  cv::Mat image = cv::imread(path, cv::IMREAD_UNCHANGED | cv::IMREAD_IGNORE_ORIENTATION);
  if (image.empty()) throw std::runtime_error("image '" + path + "' cannot be decoded");
  return image;
}

int Run(const CommandLine& cl) {
  if (cl.positional().size() != 2) throw UsageError("expected PAR_FILE and OUT_DIR");
  const std::string par_file = cl.positional()[0];
  const fs::path out_dir = cl.positional()[1];
  const int subsample = cl.GetInt("subsample", 1, 1, 1000);
  const int turn_every = cl.GetInt("turn_every", 3, 1, 1000);
  const int turns = cl.GetInt("turns", 2, 1, 3);
  const std::vector<SceneCamera> cameras = CamerasWithImageFiles(ReadMiddleburyCameras(par_file));
  if (cameras.empty()) throw std::runtime_error(par_file + ": none of its images is there");
  if (fs::exists(out_dir) && !fs::is_empty(out_dir)) {
    throw std::runtime_error("output folder '" + out_dir.string() + "' exists and is not empty");
  }
  fs::create_directories(out_dir);
  std::vector<SceneCamera> written;
  int turned_count = 0;
  for (size_t i = 0; i < cameras.size(); i += subsample) {
    const SceneCamera& camera = cameras[i];
    const fs::path target = out_dir / camera.name;
    const size_t kept_index = written.size();
    if (kept_index % turn_every != 0) {
      fs::copy_file(camera.image_path, target);
      written.push_back(camera);
      continue;
    }
    const cv::Mat image = ReadImage(camera.image_path);
    constexpr cv::RotateFlags kFlags[] = {cv::ROTATE_90_CLOCKWISE, cv::ROTATE_180,
                                          cv::ROTATE_90_COUNTERCLOCKWISE};
    cv::Mat turned;
    cv::rotate(image, turned, kFlags[turns - 1]);
    if (!cv::imwrite(target.string(), turned, {cv::IMWRITE_JPEG_QUALITY, 100})) {
      throw std::runtime_error("cannot write '" + target.string() + "'");
    }
    written.push_back(TurnCamera(camera, turns, image.cols, image.rows));
    written.back().image_path = target.string();
    ++turned_count;
  }
  const fs::path out_par = out_dir / fs::path(par_file).filename();
  WriteMiddleburyCameras(out_par.string(), written);
  std::cout << "loflat_turn_images: " << written.size() << " images in " << out_dir.string() << ", "
            << turned_count << " turned by " << 90 * turns << " degrees; cameras in "
            << out_par.string() << "\n";
  return 0;
}

}  // namespace
}  // namespace loflat

int main(int argc, char** argv) {
  using loflat::OptionSpec;
  loflat::CommandLine cl(
      "loflat_turn_images", "PAR_FILE OUT_DIR [options]",
      {OptionSpec{"subsample", "S", "keep every S-th image of the file's order (default 1)"},
       OptionSpec{"turn_every", "N", "turn every N-th kept image, the first included (default 3)"},
       OptionSpec{"turns", "K", "clockwise quarter turns, 1-3 (default 2: upside down)"}});
  return loflat::RunTool("loflat_turn_images", cl, [&] {
    cl.Parse(argc, argv);
    if (cl.help_requested()) {
      std::cout << cl.Usage();
      return 0;
    }
    return loflat::Run(cl);
  });
}
