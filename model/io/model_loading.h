// Building a ready-to-run model from a weights file, or from the shipped default weights.
#pragma once

#include <string>

#include "model/io/weights_io.h"
#include "model/loflat_model.h"

namespace loflat {

struct LoadedModel {
  LoflatModel model{nullptr};
  std::string weights_path;  // empty when randomly initialised
  WeightsLoadReport report;
};

// The shipped default weights: models/<name in models/DEFAULT> under the models directory
// (LOFLAT_MODELS_DIR environment variable, else the source tree's models/). Empty if none.
std::string DefaultWeightsPath();

// Loads `weights_path` (empty: the default weights). The preset is `config_name` if given,
// else the weights' metadata "config". With no weights at all the model is randomly initialised
// (seeded) with `config_name` (default "loflat") and weights_path stays empty: callers warn.
// The model is returned in eval mode. Throws with a message naming the file on any mismatch.
LoadedModel LoadModel(const std::string& weights_path, const std::string& config_name,
                      const WeightsLoadOptions& options = {});

}  // namespace loflat
