// The three runs of sharded matching (loflat_colmap_match --plan / --shard / --merge):
// RunMatchPlan registers the images as an unsharded run does and writes the plan
// (colmap/match_plan.h); RunMatchShard matches one shard's pairs into its results file
// (colmap/shard_results.h) without opening the database; RunShardMerge merges every shard into the
// database (colmap/shard_merge.h). The database then equals an unsharded run's with the same
// options.
#pragma once

#include <cstdint>
#include <functional>
#include <iosfwd>
#include <string>

#include "colmap/colmap_match_run.h"
#include "colmap/loflat_source_options.h"
#include "colmap/match_plan.h"

namespace loflat {

struct ShardPlanRequest {
  ColmapMatchRequest match;    // registration and matching options, as for an unsharded run
  LoflatSourceOptions source;  // what the matcher is made from (recorded for the shards)
  std::string shard_dir;
  int num_shards = 1;
};

struct ShardPlanSummary {
  int images = 0, shards = 0;
  int64_t pairs = 0, pairs_to_match = 0;  // pairs the database already holds are not sharded
  int64_t largest_shard_pairs = 0;
  int most_images_per_shard = 0;
  int64_t largest_shard_memory_bytes = 0;
  std::string plan_path;
};

// Registers the images and writes the plan. `weights_digest` gives the digest of the weights the
// matcher was made with (called once the matcher exists). Throws as RunColmapMatch, and
// std::runtime_error naming the shard folder if it holds another plan.
ShardPlanSummary RunMatchPlan(const ShardPlanRequest& request,
                              const MatchingBackendFactory& make_matcher,
                              const std::function<std::string()>& weights_digest,
                              std::ostream& log);

struct ShardRunSummary {
  int shard = 0, images = 0;
  int64_t pairs = 0, matches = 0;
  bool already_done = false;  // valid results were there: nothing was matched
  double seconds = 0;
  std::string results_path;
};

// Matches the pairs of `shard` with `matcher` (made from the plan's options, with
// `weights_digest` of its weights) from the images under `image_path`, and writes its results
// atomically; valid results already there are kept. Throws std::runtime_error naming the plan or
// shard at fault (a shard out of range, other weights or settings, a shard held by another run).
ShardRunSummary RunMatchShard(const MatchPlan& plan, const std::string& shard_dir, int shard,
                              const std::string& image_path, MatchingBackend& matcher,
                              const std::string& weights_digest, std::ostream& log);

// Merges the shards into the plan's database (`database_path`), held as an unsharded run holds
// it (`wait`, `busy_timeout_ms`), with `options` (the plan's). Throws std::runtime_error /
// DatabaseError naming the missing shards, the database or the row at fault; nothing of a failed
// batch is written.
ColmapMatchSummary RunShardMerge(const MatchPlan& plan, const std::string& shard_dir,
                                 const std::string& database_path, bool wait, int busy_timeout_ms,
                                 const ColmapMatchOptions& options, std::ostream& log);

std::string FormatPlanSummary(const ShardPlanSummary& summary);
std::string FormatShardSummary(const ShardRunSummary& summary);

}  // namespace loflat
