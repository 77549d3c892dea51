#include "sfm/camera_removal.h"

#include <filesystem>
#include <fstream>
#include <stdexcept>

namespace loflat {

namespace fs = std::filesystem;

bool ShouldRemoveDoubted(size_t doubted, size_t registered) {
  return doubted > 0 && 3 * doubted <= registered;
}

CameraRemoval RemoveCameras(const ColmapSettings& settings, const std::string& model_dir,
                            const std::vector<std::string>& names, const std::string& work_dir,
                            const std::string& log_path, std::ostream& progress,
                            double heartbeat_s) {
  CameraRemoval result;
  const fs::path work = fs::path(work_dir) / "camera_removal";
  fs::remove_all(work);
  fs::create_directories(work / "model");
  const fs::path list = work / "doubted_images.txt";
  {
    std::ofstream out(list);
    for (const std::string& name : names) out << name << "\n";
    if (!out) throw std::runtime_error("cannot write " + list.string());
  }
  result.stages.push_back(
      RunStep("loflat", "image_deleter",
              ImageDeleterCommand(settings, model_dir, (work / "model").string(), list.string()),
              log_path, progress, heartbeat_s));
  if (result.stages.back().exit_code != 0) {
    result.failed_step = "image_deleter";
    return result;
  }
  result.kept_dir = model_dir + "_with_doubted";
  fs::remove_all(result.kept_dir);
  fs::rename(model_dir, result.kept_dir);
  fs::rename(work / "model", model_dir);
  fs::remove_all(work);
  result.removed = names;
  return result;
}

}  // namespace loflat
