// A 64-bit FNV-1a digest of bytes, for telling a shard plan, its results and the weights they were
// made with apart from others (not a cryptographic hash: it guards against mix-ups and damage).
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

namespace loflat {

class ContentDigest {
 public:
  void Add(const void* data, size_t size);
  void Add(const std::string& text) { Add(text.data(), text.size()); }
  uint64_t value() const { return state_; }
  // Sixteen lower-case hexadecimal digits.
  std::string Hex() const;

 private:
  uint64_t state_ = 14695981039346656037ull;
};

// The digest of a file's bytes; throws std::runtime_error naming the file if it cannot be read.
std::string FileDigestHex(const std::string& path);

// Parses Hex()'s sixteen digits; throws std::invalid_argument on anything else.
uint64_t ParseDigestHex(const std::string& text);

}  // namespace loflat
