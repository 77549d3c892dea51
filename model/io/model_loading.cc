#include "model/io/model_loading.h"

#include <cstdlib>
#include <filesystem>
#include <fstream>

#ifndef LOFLAT_SOURCE_MODELS_DIR
#define LOFLAT_SOURCE_MODELS_DIR "models"
#endif

namespace loflat {

std::string DefaultWeightsPath() {
  const char* env = std::getenv("LOFLAT_MODELS_DIR");
  const std::filesystem::path dir = env != nullptr ? env : LOFLAT_SOURCE_MODELS_DIR;
  std::ifstream pointer(dir / "DEFAULT");
  std::string name;
  if (!pointer || !(pointer >> name)) return "";
  const std::filesystem::path path = dir / name;
  return std::filesystem::is_regular_file(path) ? path.string() : "";
}

LoadedModel LoadModel(const std::string& weights_path, const std::string& config_name,
                      const WeightsLoadOptions& options) {
  LoadedModel loaded;
  loaded.weights_path = weights_path.empty() ? DefaultWeightsPath() : weights_path;
  std::string config = config_name;
  if (!loaded.weights_path.empty()) {
    const auto metadata = ReadWeightsMetadata(loaded.weights_path);
    if (config.empty()) {
      const auto it = metadata.find("config");
      if (it == metadata.end()) {
        throw std::runtime_error("'" + loaded.weights_path +
                                 "' does not name its model config; pass --config");
      }
      config = it->second;
    }
  }
  if (config.empty()) config = "loflat";
  if (loaded.weights_path.empty()) torch::manual_seed(0);
  loaded.model = LoflatModel(ModelConfig::Preset(config));
  if (!loaded.weights_path.empty()) {
    loaded.report = LoadWeights(*loaded.model, loaded.weights_path, options);
  }
  loaded.model->eval();
  return loaded;
}

}  // namespace loflat
