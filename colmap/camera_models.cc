#include "colmap/camera_models.h"

#include <stdexcept>

namespace loflat {

namespace {

CameraModelInfo MakeModel(int id, const std::string& name, std::vector<std::string> params) {
  CameraModelInfo model;
  model.id = id;
  model.name = name;
  model.param_names = std::move(params);
  // Every COLMAP model starts with f (or fx, fy), then cx, cy, then the extra parameters.
  const bool two_focals = model.param_names.at(0) == "fx";
  model.focal_length_idxs = two_focals ? std::vector<int>{0, 1} : std::vector<int>{0};
  const int c = two_focals ? 2 : 1;
  model.principal_point_idxs = {c, c + 1};
  for (int i = c + 2; i < static_cast<int>(model.param_names.size()); ++i) {
    model.extra_params_idxs.push_back(i);
  }
  return model;
}

std::vector<CameraModelInfo> BuildModels() {
  return {
      MakeModel(0, "SIMPLE_PINHOLE", {"f", "cx", "cy"}),
      MakeModel(1, "PINHOLE", {"fx", "fy", "cx", "cy"}),
      MakeModel(2, "SIMPLE_RADIAL", {"f", "cx", "cy", "k"}),
      MakeModel(3, "RADIAL", {"f", "cx", "cy", "k1", "k2"}),
      MakeModel(4, "OPENCV", {"fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2"}),
      MakeModel(5, "OPENCV_FISHEYE", {"fx", "fy", "cx", "cy", "k1", "k2", "k3", "k4"}),
      MakeModel(6, "FULL_OPENCV",
                {"fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6"}),
      MakeModel(7, "FOV", {"fx", "fy", "cx", "cy", "omega"}),
      MakeModel(8, "SIMPLE_RADIAL_FISHEYE", {"f", "cx", "cy", "k"}),
      MakeModel(9, "RADIAL_FISHEYE", {"f", "cx", "cy", "k1", "k2"}),
      MakeModel(10, "THIN_PRISM_FISHEYE",
                {"fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "sx1", "sy1"}),
  };
}

std::string ValidNames() {
  std::string names;
  for (const CameraModelInfo& model : CameraModels()) {
    names += (names.empty() ? "" : ", ") + model.name;
  }
  return names;
}

}  // namespace

std::string CameraModelInfo::ParamsInfo() const {
  std::string info;
  for (const std::string& name : param_names) info += (info.empty() ? "" : ", ") + name;
  return info;
}

const std::vector<CameraModelInfo>& CameraModels() {
  static const std::vector<CameraModelInfo> models = BuildModels();
  return models;
}

const CameraModelInfo& CameraModelByName(const std::string& name) {
  for (const CameraModelInfo& model : CameraModels()) {
    if (model.name == name) return model;
  }
  throw std::invalid_argument("unknown camera model '" + name + "' (COLMAP 3.8 knows " +
                              ValidNames() + ")");
}

const CameraModelInfo& CameraModelById(int id) {
  const std::vector<CameraModelInfo>& models = CameraModels();
  if (id < 0 || id >= static_cast<int>(models.size())) {
    throw std::invalid_argument("unknown camera model id " + std::to_string(id) +
                                " (COLMAP 3.8 knows 0-" + std::to_string(models.size() - 1) + ": " +
                                ValidNames() + ")");
  }
  return models[id];
}

std::vector<double> InitialCameraParams(const CameraModelInfo& model, double focal, int64_t width,
                                        int64_t height) {
  std::vector<double> params(model.num_params(), 0.0);
  for (const int idx : model.focal_length_idxs) params[idx] = focal;
  params[model.principal_point_idxs[0]] = static_cast<double>(width) / 2.0;
  params[model.principal_point_idxs[1]] = static_cast<double>(height) / 2.0;
  if (model.name == "FOV") params[model.extra_params_idxs[0]] = 1e-2;
  return params;
}

}  // namespace loflat
