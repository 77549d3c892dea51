// The merge of a sharded run: the shards' raw matches are replayed, in the plan's order (the order
// an unsharded run matches in, whatever order the shards finished in), through the same keypoint
// merging, verification and transactional writes as an unsharded run (MatchIntoDatabase), so the
// database ends up the same and an interrupted merge resumes like an unsharded run.
#pragma once

#include <iosfwd>
#include <map>
#include <memory>
#include <string>
#include <unordered_map>
#include <vector>

#include "colmap/colmap_database.h"
#include "colmap/colmap_matching.h"
#include "colmap/match_plan.h"
#include "colmap/pair_match_source.h"
#include "colmap/shard_results.h"

namespace loflat {

// The shards of `plan` whose results in `shard_dir` are missing (damaged or stale ones count as
// missing), ascending.
std::vector<int> MissingShards(const MatchPlan& plan, const std::string& shard_dir);

// Pairs matched by the shards of a plan, as a PairMatchSource: Match reads the pair from the shard
// that holds it, PixelScale is the one the shard recorded, the fingerprint the plan's.
class ShardReplaySource : public PairMatchSource {
 public:
  // Opens every shard's results with a progress line on `log`; throws std::runtime_error naming
  // the shards without (valid) results and how to make them.
  ShardReplaySource(const MatchPlan& plan, const std::string& shard_dir, std::ostream& log);

  std::vector<PointMatch> Match(int a, int b) override;
  double PixelScale(int index) override;
  std::vector<float> GlobalDescriptor(int) override { return {}; }
  std::string Fingerprint() const override { return fingerprint_; }
  double ImageSeconds() const override { return image_seconds_; }
  double PairSeconds() const override { return pair_seconds_; }

 private:
  std::string fingerprint_;
  std::vector<std::unique_ptr<ShardResults>> shards_;
  std::unordered_map<uint64_t, int> shard_of_pair_;
  std::map<uint32_t, double> pixel_scales_;
  double image_seconds_ = 0, pair_seconds_ = 0;
};

// Throws DatabaseError naming the database unless it lists exactly the plan's images (ids, names,
// cameras, in order).
void CheckPlanImages(const MatchPlan& plan, const std::vector<ImageRow>& images,
                     const std::string& database_path);

// Merges the shards of `plan`, opened as `source`, into `database` (which must list the plan's
// images) with `options` (the plan's: its pairs are taken from the plan).
ColmapMatchSummary MergeShards(ColmapDatabase& database, const MatchPlan& plan,
                               ShardReplaySource& source, ColmapMatchOptions options,
                               std::ostream& log);

}  // namespace loflat
