// Removing the cameras a model's own matches contradict (camera_support.h) from that model. A
// camera registered through false two-view geometries is worse than a missing one: the user cannot
// tell it from the right ones, so the model is cut to the cameras its matches bear out.
#pragma once

#include <iosfwd>
#include <string>
#include <vector>

#include "sfm/colmap_commands.h"
#include "sfm/step_runner.h"

namespace loflat {

// Whether to remove `doubted` of `registered` cameras: only a minority (at most a third). When
// most cameras are contradicted, the matches are what is inconsistent, not the cameras, and
// nothing is removed (they are still named).
bool ShouldRemoveDoubted(size_t doubted, size_t registered);

struct CameraRemoval {
  std::vector<std::string> removed;  // image names
  std::string kept_dir;              // the model before removal, model_dir + "_with_doubted"
  std::vector<StageTime> stages;     // image_deleter
  std::string failed_step;           // empty on success; model_dir is unchanged after a failure
};

// Runs `colmap image_deleter` on `model_dir` for `names` (written to a list in `work_dir`), then
// moves `model_dir` to `model_dir`_with_doubted and the result to `model_dir`. The colmap output
// goes to `log_path`. Throws std::runtime_error if folders cannot be created or moved.
CameraRemoval RemoveCameras(const ColmapSettings& settings, const std::string& model_dir,
                            const std::vector<std::string>& names, const std::string& work_dir,
                            const std::string& log_path, std::ostream& progress,
                            double heartbeat_s = 15.0);

}  // namespace loflat
