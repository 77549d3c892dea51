// The plan of a sharded loflat_colmap_match run: the registered images, every pair in the order an
// unsharded run matches them, which shard matches each, and what the matches must be made with
// (options by command-line name, the matcher's fingerprint and the weights' digest), so that shard
// and merge runs refuse anything else. Written once into the shard folder as text, atomically,
// with a digest of its own text that names it (PlanId) in every shard's results.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "colmap/pair_selection.h"

namespace loflat {

struct PlannedImage {
  uint32_t image_id = 0, camera_id = 0;
  int64_t width = 0, height = 0;
  std::string name;  // relative to image_path, as the database lists it
};

struct MatchPlan {
  std::string database_path, image_path;       // absolute
  std::string fingerprint;                     // the matcher's PairMatchSource::Fingerprint
  std::string weights_digest;                  // FileDigestHex of the weights ("none" without)
  std::map<std::string, std::string> options;  // what decides the matches, by option name
  std::vector<PlannedImage> images;            // the database's images; pair indices refer here
  std::vector<ImagePair> pairs;                // in the order the merge writes them
  // The shard of each pair, or kDone for a pair the database already holds.
  std::vector<int> shard_of_pair;
  int num_shards = 1;
  std::vector<int64_t> shard_memory_bytes;  // estimated peak of each shard's run

  static constexpr int kDone = -1;
};

// Shards for `pairs` (indices into num_images images), each a run of equal size (within one pair)
// of one of two orders, whichever makes the shards need fewer images in all: the order given
// (local already for sequential pairs), or rows of about num_images / sqrt(2 num_shards) first
// images ordered by second image (a shard of exhaustive pairs then needs a band of images times a
// range, not all of them). Returns the shard of each pair, in the order given. Throws
// std::invalid_argument on num_shards < 1 or an index out of range.
std::vector<int> AssignShards(const std::vector<ImagePair>& pairs, int num_images, int num_shards);

// The pairs of `shard` in plan order, and the images they need (ascending).
std::vector<ImagePair> PairsOfShard(const MatchPlan& plan, int shard);
std::vector<uint32_t> ImagesOfShard(const MatchPlan& plan, int shard);

// The plan's file in a shard folder.
std::string PlanPath(const std::string& shard_dir);

// Text form (ends with the digest of what precedes it) and its parse; ParsePlan throws
// std::runtime_error naming `source` and the line at fault on anything malformed or damaged.
std::string SerializePlan(const MatchPlan& plan);
MatchPlan ParsePlan(const std::string& text, const std::string& source);

// The digest of the plan's text: what its shards' results carry.
uint64_t PlanId(const MatchPlan& plan);

// Writes PlanPath(shard_dir) atomically (creating the folder). If a plan is there already it must
// be the same plan (then nothing changes), else throws std::runtime_error naming the folder.
void WritePlan(const MatchPlan& plan, const std::string& shard_dir);

// Reads PlanPath(shard_dir); throws std::runtime_error naming it if missing or damaged.
MatchPlan ReadPlan(const std::string& shard_dir);

}  // namespace loflat
