// The raw matches of one shard of a plan (colmap/match_plan.h), as its shard run writes them and
// the merge reads them back: one file per shard in the shard folder, written atomically
// (colmap/atomic_file.h), so a file under its name is always complete.
//
// Little-endian: magic "LFSR", uint32 version (1), uint32 shard, uint64 plan id, uint64 pair
// count; per pair uint32 a, uint32 b (plan image indices), uint64 match count, then per match
// five float32 (x0, y0, x1, y1, confidence, bit for bit as the matcher gave them); then uint64
// image count, per image uint32 index and float64 pixel scale (PairMatchSource::PixelScale);
// float64 feature seconds, float64 pair seconds; uint64 digest (FNV-1a of every byte before it);
// magic "LFEN".
#pragma once

#include <cstdint>
#include <fstream>
#include <map>
#include <memory>
#include <string>
#include <unordered_map>
#include <vector>

#include "colmap/atomic_file.h"
#include "colmap/content_digest.h"
#include "colmap/pair_selection.h"
#include "common/point_match.h"

namespace loflat {

// The results file of `shard` in a shard folder.
std::string ShardResultsPath(const std::string& shard_dir, int shard);

class ShardResultsWriter {
 public:
  // Starts `path` (its temporary file) for `num_pairs` pairs.
  ShardResultsWriter(const std::string& path, uint64_t plan_id, int shard, uint64_t num_pairs);

  void AddPair(const ImagePair& pair, const std::vector<PointMatch>& matches);
  void SetPixelScale(uint32_t image, double scale) { pixel_scales_[image] = scale; }
  // Writes the trailer and makes the file durable under its name; throws std::logic_error if the
  // number of pairs added is not the one announced.
  void Commit(double image_seconds, double pair_seconds);

 private:
  void Put(const void* data, size_t size);
  void PutU32(uint32_t v);
  void PutU64(uint64_t v);
  void PutF64(double v);

  AtomicFileWriter file_;
  ContentDigest digest_;
  uint64_t num_pairs_ = 0, added_ = 0;
  std::map<uint32_t, double> pixel_scales_;
  std::vector<uint8_t> scratch_;
};

// A shard's results, checked whole (digest, plan, shard) on opening and then read pair by pair.
class ShardResults {
 public:
  // Throws std::runtime_error naming `path` if it is missing, damaged, or of another plan or
  // shard.
  ShardResults(const std::string& path, uint64_t plan_id, int shard);

  bool Has(const ImagePair& pair) const { return index_.count(Key(pair)) > 0; }
  // The matches of `pair` as written; throws std::out_of_range if the shard does not hold it.
  std::vector<PointMatch> Read(const ImagePair& pair);

  std::vector<ImagePair> pairs() const { return pairs_; }
  const std::map<uint32_t, double>& pixel_scales() const { return pixel_scales_; }
  double image_seconds() const { return image_seconds_; }
  double pair_seconds() const { return pair_seconds_; }
  const std::string& path() const { return path_; }

 private:
  struct Entry {
    uint64_t offset, count;
  };
  static uint64_t Key(const ImagePair& p) { return (uint64_t{p.a} << 32) | p.b; }
  void Scan(uint64_t plan_id, int shard);

  std::string path_;
  std::ifstream in_;
  std::unordered_map<uint64_t, Entry> index_;
  std::vector<ImagePair> pairs_;
  std::map<uint32_t, double> pixel_scales_;
  double image_seconds_ = 0, pair_seconds_ = 0;
};

}  // namespace loflat
