#include "model/io/safetensors.h"

#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <vector>

namespace loflat {
namespace {

using nlohmann::json;

struct DtypeEntry {
  const char* name;
  torch::ScalarType type;
};
constexpr DtypeEntry kDtypes[] = {
    {"F32", torch::kFloat32}, {"F16", torch::kFloat16}, {"BF16", torch::kBFloat16},
    {"F64", torch::kFloat64}, {"I64", torch::kInt64},   {"I32", torch::kInt32},
    {"U8", torch::kUInt8},    {"BOOL", torch::kBool},
};

torch::ScalarType ParseDtype(const std::string& name, const std::string& where) {
  for (const auto& d : kDtypes) {
    if (name == d.name) return d.type;
  }
  throw std::runtime_error(where + ": unsupported dtype '" + name + "'");
}

std::string DtypeName(torch::ScalarType type) {
  for (const auto& d : kDtypes) {
    if (type == d.type) return d.name;
  }
  throw std::runtime_error(std::string("safetensors: cannot store dtype ") + c10::toString(type));
}

uint64_t ReadU64LittleEndian(const unsigned char* bytes) {
  uint64_t value = 0;
  for (int i = 7; i >= 0; --i) value = (value << 8) | bytes[i];
  return value;
}

// The parsed JSON header; leaves `in` at the first data byte.
struct Header {
  json entries;
  uint64_t data_size = 0;
};

Header ReadHeader(std::ifstream& in, const std::string& path) {
  if (!in) throw std::runtime_error("cannot open weights file '" + path + "'");
  in.seekg(0, std::ios::end);
  const auto file_size = static_cast<uint64_t>(in.tellg());
  in.seekg(0);
  unsigned char size_bytes[8];
  if (file_size < 8 || !in.read(reinterpret_cast<char*>(size_bytes), 8)) {
    throw std::runtime_error("'" + path + "' is not a safetensors file (too short)");
  }
  const uint64_t header_size = ReadU64LittleEndian(size_bytes);
  if (header_size == 0 || header_size > file_size - 8 || header_size > (100u << 20)) {
    throw std::runtime_error("'" + path + "' is not a safetensors file (bad header length)");
  }
  std::string header_text(header_size, '\0');
  in.read(header_text.data(), static_cast<std::streamsize>(header_size));
  Header header;
  try {
    header.entries = json::parse(header_text);
  } catch (const json::exception& e) {
    throw std::runtime_error("'" + path + "': corrupt safetensors header: " + e.what());
  }
  if (!header.entries.is_object()) {
    throw std::runtime_error("'" + path + "': header is not an object");
  }
  header.data_size = file_size - 8 - header_size;
  return header;
}

std::map<std::string, std::string> ParseMetadata(const json& entries, const std::string& path) {
  std::map<std::string, std::string> metadata;
  const auto it = entries.find("__metadata__");
  if (it == entries.end()) return metadata;
  try {
    for (const auto& [key, value] : it->items()) metadata[key] = value.get<std::string>();
  } catch (const json::exception& e) {
    throw std::runtime_error("'" + path + "': malformed __metadata__: " + e.what());
  }
  return metadata;
}

}  // namespace

std::map<std::string, std::string> ReadSafetensorsMetadata(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return ParseMetadata(ReadHeader(in, path).entries, path);
}

TensorFile ReadSafetensors(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  const Header parsed = ReadHeader(in, path);
  const json& header = parsed.entries;
  const uint64_t data_size = parsed.data_size;
  std::vector<char> data(data_size);
  if (data_size > 0 && !in.read(data.data(), static_cast<std::streamsize>(data_size))) {
    throw std::runtime_error("'" + path + "': cannot read tensor data");
  }

  TensorFile file;
  file.metadata = ParseMetadata(header, path);
  try {
    for (const auto& [name, entry] : header.items()) {
      if (name == "__metadata__") continue;
      const std::string where = "'" + path + "' tensor '" + name + "'";
      const torch::ScalarType type = ParseDtype(entry.at("dtype").get<std::string>(), where);
      const auto shape = entry.at("shape").get<std::vector<int64_t>>();
      const auto offsets = entry.at("data_offsets").get<std::vector<uint64_t>>();
      int64_t numel = 1;
      for (const int64_t s : shape) {
        if (s < 0) throw std::runtime_error(where + ": negative dimension");
        numel *= s;
      }
      const uint64_t bytes = static_cast<uint64_t>(numel) * torch::elementSize(type);
      if (offsets.size() != 2 || offsets[1] < offsets[0] || offsets[1] > data_size ||
          offsets[1] - offsets[0] != bytes) {
        throw std::runtime_error(where + ": data_offsets do not match its shape or the file size");
      }
      torch::Tensor tensor = torch::empty(shape, torch::TensorOptions().dtype(type));
      if (bytes > 0) std::memcpy(tensor.data_ptr(), data.data() + offsets[0], bytes);
      file.tensors.emplace(name, std::move(tensor));
    }
  } catch (const json::exception& e) {
    throw std::runtime_error("'" + path + "': malformed safetensors header: " + e.what());
  }
  return file;
}

void WriteSafetensors(const std::string& path, const TensorFile& file) {
  json header = json::object();
  if (!file.metadata.empty()) header["__metadata__"] = file.metadata;
  uint64_t offset = 0;
  std::vector<torch::Tensor> ordered;
  for (const auto& [name, tensor] : file.tensors) {  // std::map: sorted by name
    const torch::Tensor t = tensor.detach().to(torch::kCPU).contiguous();
    const uint64_t bytes = static_cast<uint64_t>(t.numel()) * t.element_size();
    header[name] = {{"dtype", DtypeName(t.scalar_type())},
                    {"shape", t.sizes().vec()},
                    {"data_offsets", {offset, offset + bytes}}};
    offset += bytes;
    ordered.push_back(t);
  }
  std::string header_text = header.dump();
  header_text.append((8 - header_text.size() % 8) % 8, ' ');  // align the data to 8 bytes

  const std::string temp = path + ".tmp";
  {
    std::ofstream out(temp, std::ios::binary | std::ios::trunc);
    if (!out) throw std::runtime_error("cannot write weights file '" + temp + "'");
    unsigned char size_bytes[8];
    uint64_t size = header_text.size();
    for (unsigned char& byte : size_bytes) {
      byte = static_cast<unsigned char>(size & 0xff);
      size >>= 8;
    }
    out.write(reinterpret_cast<const char*>(size_bytes), 8);
    out.write(header_text.data(), static_cast<std::streamsize>(header_text.size()));
    for (const auto& t : ordered) {
      out.write(static_cast<const char*>(t.data_ptr()),
                static_cast<std::streamsize>(t.numel() * t.element_size()));
    }
    if (!out.flush()) throw std::runtime_error("failed writing weights file '" + temp + "'");
  }
  std::filesystem::rename(temp, path);
}

}  // namespace loflat
