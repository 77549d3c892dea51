#include "colmap/shard_results.h"

#include <cstdio>
#include <cstring>
#include <filesystem>
#include <stdexcept>

namespace loflat {

namespace {

constexpr char kMagic[4] = {'L', 'F', 'S', 'R'};
constexpr char kEndMagic[4] = {'L', 'F', 'E', 'N'};
constexpr uint32_t kVersion = 1;
constexpr size_t kMatchBytes = 5 * 4;

void EncodeU32(uint32_t v, uint8_t* out) {
  for (int i = 0; i < 4; ++i) out[i] = static_cast<uint8_t>(v >> (8 * i));
}
uint32_t DecodeU32(const uint8_t* p) {
  uint32_t v = 0;
  for (int i = 0; i < 4; ++i) v |= static_cast<uint32_t>(p[i]) << (8 * i);
  return v;
}
uint64_t DecodeU64(const uint8_t* p) {
  uint64_t v = 0;
  for (int i = 0; i < 8; ++i) v |= static_cast<uint64_t>(p[i]) << (8 * i);
  return v;
}
uint32_t FloatBits(float f) {
  uint32_t bits;
  std::memcpy(&bits, &f, sizeof(bits));
  return bits;
}
float BitsFloat(uint32_t bits) {
  float f;
  std::memcpy(&f, &bits, sizeof(f));
  return f;
}
double BitsDouble(uint64_t bits) {
  double d;
  std::memcpy(&d, &bits, sizeof(d));
  return d;
}

void DecodeMatches(const uint8_t* p, uint64_t count, std::vector<PointMatch>* out) {
  out->resize(count);
  for (uint64_t i = 0; i < count; ++i, p += kMatchBytes) {
    (*out)[i] = {BitsFloat(DecodeU32(p)), BitsFloat(DecodeU32(p + 4)), BitsFloat(DecodeU32(p + 8)),
                 BitsFloat(DecodeU32(p + 12)), BitsFloat(DecodeU32(p + 16))};
  }
}

// Sequential reads that feed the digest and know their offset, with errors naming the file.
class DigestingReader {
 public:
  DigestingReader(std::ifstream& in, const std::string& path) : in_(in), path_(path) {}

  void Read(void* data, size_t size, bool digest = true) {
    in_.read(static_cast<char*>(data), static_cast<std::streamsize>(size));
    if (static_cast<size_t>(in_.gcount()) != size) Fail("is truncated");
    if (digest) digest_.Add(data, size);
    offset_ += size;
  }
  uint32_t U32() {
    uint8_t b[4];
    Read(b, 4);
    return DecodeU32(b);
  }
  uint64_t U64(bool digest = true) {
    uint8_t b[8];
    Read(b, 8, digest);
    return DecodeU64(b);
  }
  double F64() { return BitsDouble(U64()); }
  // Reads `size` bytes into the digest only.
  void Skip(uint64_t size) {
    uint8_t buffer[1 << 14];
    while (size > 0) {
      const size_t chunk = static_cast<size_t>(std::min<uint64_t>(size, sizeof(buffer)));
      Read(buffer, chunk);
      size -= chunk;
    }
  }
  [[noreturn]] void Fail(const std::string& why) const {
    throw std::runtime_error("shard results '" + path_ + "' " + why +
                             "; remove it and run its shard again");
  }
  uint64_t offset() const { return offset_; }
  uint64_t digest() const { return digest_.value(); }

 private:
  std::ifstream& in_;
  const std::string& path_;
  ContentDigest digest_;
  uint64_t offset_ = 0;
};

}  // namespace

std::string ShardResultsPath(const std::string& shard_dir, int shard) {
  char name[64];
  std::snprintf(name, sizeof(name), "shard-%05d.matches", shard);
  return (std::filesystem::path(shard_dir) / name).string();
}

ShardResultsWriter::ShardResultsWriter(const std::string& path, uint64_t plan_id, int shard,
                                       uint64_t num_pairs)
    : file_(path), num_pairs_(num_pairs) {
  Put(kMagic, 4);
  PutU32(kVersion);
  PutU32(static_cast<uint32_t>(shard));
  PutU64(plan_id);
  PutU64(num_pairs);
}

void ShardResultsWriter::Put(const void* data, size_t size) {
  file_.Write(data, size);
  digest_.Add(data, size);
}

void ShardResultsWriter::PutU32(uint32_t v) {
  uint8_t b[4];
  EncodeU32(v, b);
  Put(b, 4);
}

void ShardResultsWriter::PutU64(uint64_t v) {
  PutU32(static_cast<uint32_t>(v));
  PutU32(static_cast<uint32_t>(v >> 32));
}

void ShardResultsWriter::PutF64(double v) {
  uint64_t bits;
  std::memcpy(&bits, &v, sizeof(bits));
  PutU64(bits);
}

void ShardResultsWriter::AddPair(const ImagePair& pair, const std::vector<PointMatch>& matches) {
  if (added_ == num_pairs_) throw std::logic_error("ShardResultsWriter: more pairs than announced");
  PutU32(pair.a);
  PutU32(pair.b);
  PutU64(matches.size());
  scratch_.resize(matches.size() * kMatchBytes);
  uint8_t* p = scratch_.data();
  for (const PointMatch& m : matches) {
    for (const float v : {m.x0, m.y0, m.x1, m.y1, m.confidence}) {
      EncodeU32(FloatBits(v), p);
      p += 4;
    }
  }
  Put(scratch_.data(), scratch_.size());
  ++added_;
}

void ShardResultsWriter::Commit(double image_seconds, double pair_seconds) {
  if (added_ != num_pairs_) {
    throw std::logic_error("ShardResultsWriter: " + std::to_string(added_) + " of " +
                           std::to_string(num_pairs_) + " pairs added");
  }
  PutU64(pixel_scales_.size());
  for (const auto& [image, scale] : pixel_scales_) {
    PutU32(image);
    PutF64(scale);
  }
  PutF64(image_seconds);
  PutF64(pair_seconds);
  const uint64_t digest = digest_.value();
  PutU64(digest);
  file_.Write(kEndMagic, 4);
  file_.Commit();
}

ShardResults::ShardResults(const std::string& path, uint64_t plan_id, int shard)
    : path_(path), in_(path, std::ios::binary) {
  if (!in_) {
    throw std::runtime_error("shard " + std::to_string(shard) + " has no results ('" + path +
                             "'); run it with --shard " + std::to_string(shard));
  }
  Scan(plan_id, shard);
}

void ShardResults::Scan(uint64_t plan_id, int shard) {
  DigestingReader reader(in_, path_);
  char magic[4];
  reader.Read(magic, 4);
  if (std::memcmp(magic, kMagic, 4) != 0) reader.Fail("is not a shard results file");
  const uint32_t version = reader.U32();
  if (version != kVersion) reader.Fail("has unknown version " + std::to_string(version));
  const uint32_t stored_shard = reader.U32();
  if (stored_shard != static_cast<uint32_t>(shard)) {
    reader.Fail("holds shard " + std::to_string(stored_shard) + ", not " + std::to_string(shard));
  }
  if (reader.U64() != plan_id) reader.Fail("was made for another plan");
  const uint64_t num_pairs = reader.U64();
  for (uint64_t i = 0; i < num_pairs; ++i) {
    ImagePair pair{};
    pair.a = reader.U32();
    pair.b = reader.U32();
    const uint64_t count = reader.U64();
    if (count > (uint64_t{1} << 40) / kMatchBytes) reader.Fail("has an absurd match count");
    if (!index_.emplace(Key(pair), Entry{reader.offset(), count}).second) {
      reader.Fail("repeats pair (" + std::to_string(pair.a) + ", " + std::to_string(pair.b) + ")");
    }
    pairs_.push_back(pair);
    reader.Skip(count * kMatchBytes);
  }
  const uint64_t num_scales = reader.U64();
  for (uint64_t i = 0; i < num_scales; ++i) {
    const uint32_t image = reader.U32();
    pixel_scales_[image] = reader.F64();
  }
  image_seconds_ = reader.F64();
  pair_seconds_ = reader.F64();
  const uint64_t expected = reader.digest();
  if (reader.U64(false) != expected) reader.Fail("is damaged (its digest does not match)");
  reader.Read(magic, 4, false);
  if (std::memcmp(magic, kEndMagic, 4) != 0) reader.Fail("has no end marker");
  if (in_.peek() != std::char_traits<char>::eof()) reader.Fail("has bytes after its end");
  in_.clear();
}

std::vector<PointMatch> ShardResults::Read(const ImagePair& pair) {
  const auto found = index_.find(Key(pair));
  if (found == index_.end()) {
    throw std::out_of_range("shard results '" + path_ + "' hold no pair (" +
                            std::to_string(pair.a) + ", " + std::to_string(pair.b) + ")");
  }
  std::vector<uint8_t> bytes(found->second.count * kMatchBytes);
  in_.clear();
  in_.seekg(static_cast<std::streamoff>(found->second.offset));
  in_.read(reinterpret_cast<char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
  if (static_cast<size_t>(in_.gcount()) != bytes.size()) {
    throw std::runtime_error("shard results '" + path_ + "' changed while being read");
  }
  std::vector<PointMatch> matches;
  DecodeMatches(bytes.data(), found->second.count, &matches);
  return matches;
}

}  // namespace loflat
