// Reading and writing the safetensors container (an 8-byte little-endian header length, a JSON
// header naming each tensor's dtype, shape and byte range, then the raw little-endian bytes).
// It is the project's weights format: simple, language-neutral, and free of pickled code.
#pragma once

#include <torch/torch.h>

#include <map>
#include <string>

namespace loflat {

struct TensorFile {
  std::map<std::string, torch::Tensor> tensors;  // CPU, contiguous
  std::map<std::string, std::string> metadata;   // the header's "__metadata__"
};

// Supported dtypes: F32, F16, BF16, F64, I64, I32, U8, BOOL. Throws std::runtime_error naming the
// file and what is wrong with it (missing, truncated, bad header, overlapping ranges).
TensorFile ReadSafetensors(const std::string& path);

// Only the header's "__metadata__" (the tensor data are not read).
std::map<std::string, std::string> ReadSafetensorsMetadata(const std::string& path);

// Writes to `path` via a temporary file and rename, so a failure never leaves a partial file.
void WriteSafetensors(const std::string& path, const TensorFile& file);

}  // namespace loflat
