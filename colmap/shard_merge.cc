#include "colmap/shard_merge.h"

#include <filesystem>
#include <ostream>
#include <stdexcept>

#include "common/progress.h"

namespace loflat {

namespace {

uint64_t PairKey(uint32_t a, uint32_t b) {
  return (uint64_t{a} << 32) | b;
}

std::string ShardList(const std::vector<int>& shards) {
  std::string list;
  for (size_t i = 0; i < shards.size() && i < 20; ++i) {
    list += (i ? ", " : "") + std::to_string(shards[i]);
  }
  if (shards.size() > 20) list += ", ...";
  return list;
}

}  // namespace

std::vector<int> MissingShards(const MatchPlan& plan, const std::string& shard_dir) {
  const uint64_t id = PlanId(plan);
  std::vector<int> missing;
  for (int k = 0; k < plan.num_shards; ++k) {
    try {
      ShardResults results(ShardResultsPath(shard_dir, k), id, k);
    } catch (const std::runtime_error&) {
      missing.push_back(k);
    }
  }
  return missing;
}

ShardReplaySource::ShardReplaySource(const MatchPlan& plan, const std::string& shard_dir,
                                     std::ostream& log)
    : fingerprint_(plan.fingerprint) {
  const uint64_t id = PlanId(plan);
  std::vector<int> missing;
  std::string first_problem;
  ProgressLine progress("reading shard results", plan.num_shards, "shards", log);
  for (int k = 0; k < plan.num_shards; ++k) {
    try {
      shards_.push_back(std::make_unique<ShardResults>(ShardResultsPath(shard_dir, k), id, k));
    } catch (const std::runtime_error& e) {
      if (missing.empty()) first_problem = e.what();
      missing.push_back(k);
      shards_.push_back(nullptr);
    }
    progress.Update(k + 1);
  }
  progress.Finish();
  if (!missing.empty()) {
    throw std::runtime_error(std::to_string(missing.size()) + " of " +
                             std::to_string(plan.num_shards) + " shard(s) of '" + shard_dir +
                             "' have no results yet (" + ShardList(missing) +
                             "); run them with --shard K (" + first_problem + ")");
  }
  for (size_t i = 0; i < plan.pairs.size(); ++i) {
    const int k = plan.shard_of_pair[i];
    if (k == MatchPlan::kDone) continue;
    if (!shards_[k]->Has(plan.pairs[i])) {
      throw std::runtime_error("shard results '" + shards_[k]->path() + "' lack pair (" +
                               std::to_string(plan.pairs[i].a) + ", " +
                               std::to_string(plan.pairs[i].b) + ") of the plan");
    }
    shard_of_pair_[PairKey(plan.pairs[i].a, plan.pairs[i].b)] = k;
  }
  for (const auto& shard : shards_) {
    for (const auto& [image, scale] : shard->pixel_scales()) {
      const auto [it, inserted] = pixel_scales_.emplace(image, scale);
      if (!inserted && it->second != scale) {
        throw std::runtime_error("shard results '" + shard->path() + "' give image " +
                                 std::to_string(image) + " another pixel scale than another shard");
      }
    }
    image_seconds_ += shard->image_seconds();
    pair_seconds_ += shard->pair_seconds();
  }
}

std::vector<PointMatch> ShardReplaySource::Match(int a, int b) {
  const auto found = shard_of_pair_.find(PairKey(a, b));
  if (found == shard_of_pair_.end()) {
    throw std::out_of_range("no shard of the plan matched pair (" + std::to_string(a) + ", " +
                            std::to_string(b) + ")");
  }
  return shards_[found->second]->Read(
      ImagePair{static_cast<uint32_t>(a), static_cast<uint32_t>(b)});
}

double ShardReplaySource::PixelScale(int index) {
  const auto found = pixel_scales_.find(static_cast<uint32_t>(index));
  if (found == pixel_scales_.end()) {
    throw std::out_of_range("no shard recorded the pixel scale of image " + std::to_string(index));
  }
  return found->second;
}

void CheckPlanImages(const MatchPlan& plan, const std::vector<ImageRow>& images,
                     const std::string& database_path) {
  auto refuse = [&](const std::string& why) {
    throw DatabaseError("database '" + database_path +
                        "' is not the one the plan registered: " + why + ". Nothing was changed");
  };
  if (images.size() != plan.images.size()) {
    refuse("it lists " + std::to_string(images.size()) + " images, the plan " +
           std::to_string(plan.images.size()));
  }
  for (size_t i = 0; i < images.size(); ++i) {
    const PlannedImage& planned = plan.images[i];
    if (images[i].image_id != planned.image_id || images[i].name != planned.name ||
        images[i].camera_id != planned.camera_id) {
      refuse("image " + std::to_string(images[i].image_id) + " '" + images[i].name +
             "' differs from the plan's image " + std::to_string(planned.image_id) + " '" +
             planned.name + "'");
    }
  }
}

ColmapMatchSummary MergeShards(ColmapDatabase& database, const MatchPlan& plan,
                               ShardReplaySource& source, ColmapMatchOptions options,
                               std::ostream& log) {
  const std::vector<ImageRow> images = database.ReadImages();
  CheckPlanImages(plan, images, database.path());
  options.ordered_pairs = plan.pairs;
  return MatchIntoDatabase(database, images, source, options, log);
}

}  // namespace loflat
