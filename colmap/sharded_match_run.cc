#include "colmap/sharded_match_run.h"

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <ostream>
#include <set>
#include <stdexcept>

#include "colmap/database_claim.h"
#include "colmap/match_side_tables.h"
#include "colmap/planned_options.h"
#include "colmap/shard_merge.h"
#include "colmap/shard_results.h"
#include "common/file_lock.h"
#include "common/memory_budget.h"
#include "common/progress.h"
#include "common/stopwatch.h"

namespace loflat {

namespace {

constexpr char kPrefix[] = "loflat_colmap_match: ";

std::string Absolute(const std::string& path) {
  return std::filesystem::absolute(path).lexically_normal().string();
}

std::vector<PlannedImage> PlanImages(const std::vector<ImageRow>& images,
                                     const NamedImageSizes& sizes) {
  std::map<std::string, ImageSize> by_name(sizes.begin(), sizes.end());
  std::vector<PlannedImage> planned;
  for (const ImageRow& image : images) {
    const auto found = by_name.find(image.name);
    if (found == by_name.end()) {
      throw std::logic_error("image '" + image.name + "' was registered without its size");
    }
    planned.push_back(
        {image.image_id, image.camera_id, found->second.width, found->second.height, image.name});
  }
  return planned;
}

NamedImageSizes SizesOf(const MatchPlan& plan, const std::vector<uint32_t>& indices) {
  NamedImageSizes sizes;
  for (const uint32_t i : indices) {
    sizes.emplace_back(plan.images[i].name, ImageSize{plan.images[i].width, plan.images[i].height});
  }
  return sizes;
}

// The pairs the plan lists, the shard of each (kDone for those the database holds already).
void ShardPairs(MatchPlan& plan, const std::vector<ImageRow>& images,
                const std::set<uint64_t>& done) {
  std::vector<ImagePair> todo;
  std::vector<size_t> todo_index;
  plan.shard_of_pair.assign(plan.pairs.size(), MatchPlan::kDone);
  for (size_t i = 0; i < plan.pairs.size(); ++i) {
    const ImagePair& p = plan.pairs[i];
    if (done.count(PairId(images[p.a].image_id, images[p.b].image_id)) > 0) continue;
    todo.push_back(p);
    todo_index.push_back(i);
  }
  const std::vector<int> shards =
      AssignShards(todo, static_cast<int>(images.size()), plan.num_shards);
  for (size_t k = 0; k < todo.size(); ++k) plan.shard_of_pair[todo_index[k]] = shards[k];
}

ShardPlanSummary SummarizePlan(const MatchPlan& plan, const std::string& path) {
  ShardPlanSummary s;
  s.images = static_cast<int>(plan.images.size());
  s.shards = plan.num_shards;
  s.pairs = static_cast<int64_t>(plan.pairs.size());
  s.plan_path = path;
  for (int k = 0; k < plan.num_shards; ++k) {
    const int64_t pairs = static_cast<int64_t>(PairsOfShard(plan, k).size());
    s.pairs_to_match += pairs;
    s.largest_shard_pairs = std::max(s.largest_shard_pairs, pairs);
    s.most_images_per_shard =
        std::max(s.most_images_per_shard, static_cast<int>(ImagesOfShard(plan, k).size()));
    s.largest_shard_memory_bytes =
        std::max(s.largest_shard_memory_bytes, plan.shard_memory_bytes[k]);
  }
  return s;
}

// Holds shard `shard` for this run (a lock file beside its results); throws if another run has it.
FileLock LockShard(const std::string& shard_dir, int shard) {
  const std::string path = ShardResultsPath(shard_dir, shard) + ".lock";
  { std::ofstream touch(path, std::ios::app); }
  try {
    return FileLock(path, FileLock::Mode::kFailIfHeld);
  } catch (const FileLockHeld&) {
    throw std::runtime_error("shard " + std::to_string(shard) + " of '" + shard_dir +
                             "' is being matched by another run");
  }
}

bool HasValidResults(const MatchPlan& plan, const std::string& shard_dir, int shard) {
  try {
    ShardResults results(ShardResultsPath(shard_dir, shard), PlanId(plan), shard);
    return true;
  } catch (const std::runtime_error&) {
    return false;
  }
}

// The shard's matcher must be the plan's: same weights, same fingerprint for the plan's images.
void CheckMatcher(const MatchPlan& plan, MatchingBackend& matcher,
                  const std::string& weights_digest) {
  if (weights_digest != plan.weights_digest) {
    throw std::runtime_error("the weights differ from those the plan was made with (digest " +
                             weights_digest + ", the plan's " + plan.weights_digest + ")");
  }
  std::vector<cv::Size> sizes;
  for (const PlannedImage& image : plan.images) {
    sizes.emplace_back(static_cast<int>(image.width), static_cast<int>(image.height));
  }
  matcher.DeclareImageSizes(sizes);
  if (matcher.source().Fingerprint() != plan.fingerprint) {
    throw std::runtime_error("the matcher is not the plan's: '" + matcher.source().Fingerprint() +
                             "', the plan's '" + plan.fingerprint + "'");
  }
}

// A plan already in the folder for another database, shard count or options is refused before
// anything is registered (WritePlan refuses any other difference once the pairs are known).
void RefuseOtherPlan(const ShardPlanRequest& request) {
  if (!std::filesystem::exists(PlanPath(request.shard_dir))) return;
  const MatchPlan existing = ReadPlan(request.shard_dir);
  if (existing.database_path != Absolute(request.match.database_path) ||
      existing.num_shards != request.num_shards ||
      existing.options != RecordOptions(request.source, request.match.matching)) {
    throw std::runtime_error("shard folder '" + request.shard_dir +
                             "' holds the plan of another run (database, shards or options); use "
                             "an empty folder, or remove it. Nothing was changed");
  }
}

}  // namespace

ShardPlanSummary RunMatchPlan(const ShardPlanRequest& request,
                              const MatchingBackendFactory& make_matcher,
                              const std::function<std::string()>& weights_digest,
                              std::ostream& log) {
  if (request.num_shards < 1) throw std::invalid_argument("--shards must be at least 1");
  RefuseOtherPlan(request);
  ShardPlanSummary summary;
  ColmapMatchRequest match = request.match;
  match.after_registration = [&](ColmapDatabase& db, const std::vector<ImageRow>& images,
                                 const NamedImageSizes& sizes, MatchingBackend& matcher) {
    MatchPlan plan;
    plan.database_path = Absolute(request.match.database_path);
    plan.image_path = Absolute(request.match.image_path);
    plan.fingerprint = matcher.source().Fingerprint();
    plan.weights_digest = weights_digest();
    plan.options = RecordOptions(request.source, request.match.matching);
    plan.images = PlanImages(images, sizes);
    plan.num_shards = request.num_shards;
    plan.pairs = SelectMatchPairs(request.match.matching.pairs, images, matcher.source(), log);
    ShardPairs(plan, images,
               request.match.matching.overwrite ? std::set<uint64_t>{} : ReadDonePairs(db));
    const PairMemoryModel model = matcher.MemoryModel();
    ProgressLine progress("planning shards", plan.num_shards, "shards", log);
    for (int k = 0; k < plan.num_shards; ++k) {
      const NamedImageSizes shard_sizes = SizesOf(plan, ImagesOfShard(plan, k));
      plan.shard_memory_bytes.push_back(shard_sizes.empty()
                                            ? 0
                                            : EstimateRunMemory(shard_sizes, matcher, model,
                                                                request.source.resize_longer_side,
                                                                request.source.cache_bytes)
                                                  .bytes);
      progress.Update(k + 1);
    }
    progress.Finish();
    WritePlan(plan, request.shard_dir);
    summary = SummarizePlan(plan, PlanPath(request.shard_dir));
    return ColmapMatchSummary{};
  };
  RunColmapMatch(match, make_matcher, log);
  return summary;
}

ShardRunSummary RunMatchShard(const MatchPlan& plan, const std::string& shard_dir, int shard,
                              const std::string& image_path, MatchingBackend& matcher,
                              const std::string& weights_digest, std::ostream& log) {
  const auto start = SteadyClock::now();
  if (shard < 0 || shard >= plan.num_shards) {
    throw std::invalid_argument("--shard " + std::to_string(shard) + ": the plan in '" + shard_dir +
                                "' has shards 0 to " + std::to_string(plan.num_shards - 1));
  }
  ShardRunSummary summary;
  summary.shard = shard;
  summary.results_path = ShardResultsPath(shard_dir, shard);
  const FileLock lock = LockShard(shard_dir, shard);
  const std::vector<ImagePair> planned = PairsOfShard(plan, shard);
  const std::vector<uint32_t> shard_images = ImagesOfShard(plan, shard);
  summary.pairs = static_cast<int64_t>(planned.size());
  summary.images = static_cast<int>(shard_images.size());
  if (HasValidResults(plan, shard_dir, shard)) {
    summary.already_done = true;
    summary.seconds = SecondsSince(start);
    return summary;
  }
  CheckMatcher(plan, matcher, weights_digest);
  std::vector<std::string> paths;
  for (const PlannedImage& image : plan.images) {
    paths.push_back((std::filesystem::path(image_path) / image.name).string());
  }
  matcher.SetImagePaths(paths);
  PairMatchSource& source = matcher.source();
  const std::vector<ImagePair> pairs =
      planned.empty() ? planned
                      : OrderPairsForCache(planned, static_cast<int>(plan.images.size()),
                                           source.CacheCapacityImages());
  ShardResultsWriter writer(summary.results_path, PlanId(plan), shard, pairs.size());
  ProgressLine progress("shard " + std::to_string(shard), static_cast<int64_t>(pairs.size()),
                        "pairs", log);
  for (size_t i = 0; i < pairs.size(); ++i) {
    const std::vector<PointMatch> matches = source.Match(pairs[i].a, pairs[i].b);
    summary.matches += static_cast<int64_t>(matches.size());
    writer.AddPair(pairs[i], matches);
    progress.Update(
        static_cast<int64_t>(i + 1),
        std::to_string(summary.matches / static_cast<int64_t>(i + 1)) + " matches/pair");
  }
  progress.Finish();
  for (const uint32_t image : shard_images) writer.SetPixelScale(image, source.PixelScale(image));
  writer.Commit(source.ImageSeconds(), source.PairSeconds());
  summary.seconds = SecondsSince(start);
  return summary;
}

ColmapMatchSummary RunShardMerge(const MatchPlan& plan, const std::string& shard_dir,
                                 const std::string& database_path, bool wait, int busy_timeout_ms,
                                 const ColmapMatchOptions& options, std::ostream& log) {
  // Every shard's results are checked (and missing ones named) before the database is opened.
  ShardReplaySource source(plan, shard_dir, log);
  if (!std::filesystem::exists(database_path)) {
    throw std::runtime_error("database '" + database_path +
                             "' does not exist; the plan registered its images there");
  }
  DatabaseClaim claim(database_path, wait, busy_timeout_ms, log);
  if (!claim.has_database()) {
    throw std::runtime_error("database '" + database_path +
                             "' is empty; the plan registered its "
                             "images there");
  }
  return MergeShards(claim.database(), plan, source, options, log);
}

std::string FormatPlanSummary(const ShardPlanSummary& s) {
  char text[512];
  std::snprintf(text, sizeof(text),
                "plan %s | images %d | pairs %lld (%lld to match, the rest already in the "
                "database) | shards %d, at most %lld pairs and %d images each, estimated peak %s",
                s.plan_path.c_str(), s.images, static_cast<long long>(s.pairs),
                static_cast<long long>(s.pairs_to_match), s.shards,
                static_cast<long long>(s.largest_shard_pairs), s.most_images_per_shard,
                FormatBytes(s.largest_shard_memory_bytes).c_str());
  return text;
}

std::string FormatShardSummary(const ShardRunSummary& s) {
  char text[512];
  std::snprintf(
      text, sizeof(text), "shard %d | %s | pairs %lld, images %d, matches/pair %.0f | %.1f s | %s",
      s.shard, s.already_done ? "already done (kept)" : "matched", static_cast<long long>(s.pairs),
      s.images, s.pairs && !s.already_done ? static_cast<double>(s.matches) / s.pairs : 0.0,
      s.seconds, s.results_path.c_str());
  return text;
}

}  // namespace loflat
