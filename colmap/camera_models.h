// The camera models of COLMAP 3.8 (src/base/camera_models.h@3.8): ids, names, parameter order, and
// the initial parameters COLMAP gives a new camera. cameras.params must hold exactly
// num_params float64 values in this order, or COLMAP aborts when it reads the row.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace loflat {

struct CameraModelInfo {
  int id = -1;
  std::string name;
  std::vector<std::string> param_names;  // in storage order, e.g. {"f", "cx", "cy", "k"}
  std::vector<int> focal_length_idxs;    // 1 (f) or 2 (fx, fy) entries
  std::vector<int> principal_point_idxs;
  std::vector<int> extra_params_idxs;

  size_t num_params() const { return param_names.size(); }
  // "f, cx, cy, k", as COLMAP's params info string.
  std::string ParamsInfo() const;
};

// All 11 models, ordered by id (0 SIMPLE_PINHOLE ... 10 THIN_PRISM_FISHEYE).
const std::vector<CameraModelInfo>& CameraModels();

// Exact, case-sensitive names as COLMAP spells them. Throws std::invalid_argument that lists the
// valid names.
const CameraModelInfo& CameraModelByName(const std::string& name);
// Throws std::invalid_argument for an id COLMAP 3.8 does not know.
const CameraModelInfo& CameraModelById(int id);

// COLMAP's CameraModel::InitializeParams: focal length(s) = `focal`, principal point =
// (width / 2, height / 2), extra parameters 0, except FOV's omega, which COLMAP starts at 1e-2
// (omega = 0 is singular; measured with `colmap feature_extractor` 3.8).
std::vector<double> InitialCameraParams(const CameraModelInfo& model, double focal, int64_t width,
                                        int64_t height);

}  // namespace loflat
