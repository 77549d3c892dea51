#include "model/io/weights_io.h"

#include <sstream>

#include "model/io/safetensors.h"

namespace loflat {
namespace {

std::string ShapeText(const torch::Tensor& t) {
  std::ostringstream s;
  s << t.sizes();
  return s.str();
}

std::string JoinList(const std::string& title, const std::vector<std::string>& names) {
  if (names.empty()) return "";
  std::ostringstream s;
  s << "\n  " << title << " (" << names.size() << "):";
  for (const auto& n : names) s << "\n    " << n;
  return s.str();
}

}  // namespace

std::string WeightsLoadReport::Summary() const {
  std::ostringstream s;
  s << loaded.size() << " tensors loaded";
  s << JoinList("missing from the file", missing);
  s << JoinList("unexpected in the file", unexpected);
  s << JoinList("wrong shape", mismatched);
  return s.str();
}

std::map<std::string, torch::Tensor> NamedTensors(torch::nn::Module& module) {
  std::map<std::string, torch::Tensor> tensors;
  for (const auto& p : module.named_parameters()) tensors.emplace(p.key(), p.value());
  for (const auto& b : module.named_buffers()) tensors.emplace(b.key(), b.value());
  return tensors;
}

WeightsLoadReport LoadNamedTensors(torch::nn::Module& module,
                                   const std::map<std::string, torch::Tensor>& tensors,
                                   const WeightsLoadOptions& options) {
  std::map<std::string, torch::Tensor> targets = NamedTensors(module);
  WeightsLoadReport report;
  for (const auto& [name, source] : tensors) {
    const auto it = targets.find(name);
    if (it == targets.end()) {
      report.unexpected.push_back(name);
    } else if (it->second.sizes() != source.sizes()) {
      report.mismatched.push_back(name + ": file " + ShapeText(source) + " vs model " +
                                  ShapeText(it->second));
    }
  }
  for (const auto& [name, target] : targets) {
    if (tensors.count(name) == 0) report.missing.push_back(name);
  }
  const bool refused = !report.mismatched.empty() ||
                       (!report.missing.empty() && !options.allow_missing) ||
                       (!report.unexpected.empty() && !options.allow_unexpected);
  if (refused) {
    throw WeightsMismatchError("weights do not fit the model: " + report.Summary());
  }
  torch::NoGradGuard no_grad;
  for (auto& [name, target] : targets) {
    const auto it = tensors.find(name);
    if (it == tensors.end()) continue;
    target.copy_(it->second.to(target.dtype()));
    report.loaded.push_back(name);
  }
  return report;
}

WeightsLoadReport LoadWeights(torch::nn::Module& module, const std::string& path,
                              const WeightsLoadOptions& options) {
  TensorFile file = ReadSafetensors(path);
  WeightsLoadReport report;
  try {
    report = LoadNamedTensors(module, file.tensors, options);
  } catch (const WeightsMismatchError& e) {
    throw WeightsMismatchError("'" + path + "': " + e.what());
  }
  report.metadata = std::move(file.metadata);
  return report;
}

void SaveWeights(torch::nn::Module& module, const std::string& path,
                 std::map<std::string, std::string> metadata, torch::ScalarType float_type) {
  TensorFile file;
  for (const auto& [name, tensor] : NamedTensors(module)) {
    torch::Tensor t = tensor.detach().to(torch::kCPU);
    if (t.is_floating_point()) t = t.to(float_type);
    file.tensors.emplace(name, t.contiguous());
  }
  metadata["format"] = "loflat-weights";
  metadata["format_version"] = "1";
  file.metadata = std::move(metadata);
  WriteSafetensors(path, file);
}

std::map<std::string, std::string> ReadWeightsMetadata(const std::string& path) {
  const auto metadata = ReadSafetensorsMetadata(path);
  if (metadata.count("format") == 0 || metadata.at("format") != "loflat-weights") {
    throw std::runtime_error("'" + path +
                             "' is a safetensors file but not loflat weights "
                             "(metadata 'format' is not 'loflat-weights')");
  }
  return metadata;
}

}  // namespace loflat
