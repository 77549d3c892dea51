// Saving and loading a module's parameters and buffers by name (safetensors, see safetensors.h).
//
// File layout: one tensor per `named_parameters()` / `named_buffers()` entry, under the same
// dotted name (e.g. "loftr_coarse.layers.0.q_proj.weight"); float tensors in F32 or F16, the
// BatchNorm counters in I64. Metadata: "format" = "loflat-weights", "format_version" = "1",
// "config" = the ModelConfig preset name, and free-form provenance entries.
#pragma once

#include <torch/torch.h>

#include <map>
#include <stdexcept>
#include <string>
#include <vector>

namespace loflat {

struct WeightsLoadOptions {
  bool allow_missing = false;     // model tensors absent from the file keep their initial values
  bool allow_unexpected = false;  // file tensors the model does not have are ignored
};

struct WeightsLoadReport {
  std::vector<std::string> loaded;
  std::vector<std::string> missing;     // in the model, not in the file
  std::vector<std::string> unexpected;  // in the file, not in the model
  std::vector<std::string> mismatched;  // "name: file [a, b] vs model [c, d]"
  std::map<std::string, std::string> metadata;
  std::string Summary() const;
};

class WeightsMismatchError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Parameters and buffers of `module` by dotted name.
std::map<std::string, torch::Tensor> NamedTensors(torch::nn::Module& module);

// Copies `tensors` into `module` by name. Shape mismatches are always refused; missing and
// unexpected names are refused unless allowed. On refusal nothing is copied and a
// WeightsMismatchError names every offending tensor.
WeightsLoadReport LoadNamedTensors(torch::nn::Module& module,
                                   const std::map<std::string, torch::Tensor>& tensors,
                                   const WeightsLoadOptions& options = {});

WeightsLoadReport LoadWeights(torch::nn::Module& module, const std::string& path,
                              const WeightsLoadOptions& options = {});

// Float tensors are stored as `float_type` (kFloat32 or kFloat16).
void SaveWeights(torch::nn::Module& module, const std::string& path,
                 std::map<std::string, std::string> metadata,
                 torch::ScalarType float_type = torch::kFloat32);

// The metadata of a weights file ("config" names its preset); throws if it is not one.
std::map<std::string, std::string> ReadWeightsMetadata(const std::string& path);

}  // namespace loflat
