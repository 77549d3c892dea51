#include "colmap/content_digest.h"

#include <cstdio>
#include <fstream>
#include <stdexcept>
#include <vector>

namespace loflat {

void ContentDigest::Add(const void* data, size_t size) {
  const auto* bytes = static_cast<const unsigned char*>(data);
  uint64_t h = state_;
  for (size_t i = 0; i < size; ++i) {
    h ^= bytes[i];
    h *= 1099511628211ull;
  }
  state_ = h;
}

std::string ContentDigest::Hex() const {
  char text[17];
  std::snprintf(text, sizeof(text), "%016llx", static_cast<unsigned long long>(state_));
  return text;
}

std::string FileDigestHex(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error("cannot read '" + path + "'");
  ContentDigest digest;
  std::vector<char> buffer(1 << 16);
  while (in) {
    in.read(buffer.data(), static_cast<std::streamsize>(buffer.size()));
    digest.Add(buffer.data(), static_cast<size_t>(in.gcount()));
  }
  if (in.bad()) throw std::runtime_error("read error in '" + path + "'");
  return digest.Hex();
}

uint64_t ParseDigestHex(const std::string& text) {
  const bool hex =
      text.size() == 16 && text.find_first_not_of("0123456789abcdef") == std::string::npos;
  if (!hex) throw std::invalid_argument("'" + text + "' is not a 16-digit digest");
  return std::stoull(text, nullptr, 16);
}

}  // namespace loflat
