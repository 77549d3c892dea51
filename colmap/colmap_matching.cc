#include "colmap/colmap_matching.h"

#include <Eigen/Core>
#include <algorithm>
#include <cstdio>
#include <map>
#include <ostream>
#include <set>
#include <stdexcept>

#include "colmap/camera_models.h"
#include "colmap/colmap_pair_verification.h"
#include "colmap/keypoint_merging.h"
#include "colmap/match_side_tables.h"
#include "colmap/sqlite_statement.h"
#include "common/progress.h"
#include "common/stopwatch.h"

namespace loflat {

namespace {

using Clock = SteadyClock;

PinholeIntrinsics IntrinsicsOf(const CameraRow& camera) {
  const CameraModelInfo& model = CameraModelById(camera.model_id);
  PinholeIntrinsics k;
  k.fx = camera.params.at(model.focal_length_idxs.front());
  k.fy = camera.params.at(model.focal_length_idxs.back());
  k.cx = camera.params.at(model.principal_point_idxs.at(0));
  k.cy = camera.params.at(model.principal_point_idxs.at(1));
  k.prior_focal = camera.prior_focal_length;
  return k;
}

// Why the existing keypoints and matches cannot be resumed from (another tool's rows, other
// settings); empty if they can.
std::vector<std::string> ExistingDataProblems(ColmapDatabase& db,
                                              const std::vector<ImageRow>& images,
                                              const std::string& fingerprint) {
  const auto settings = ReadSettings(db);
  const std::set<image_t> ours = ImagesWithMergerState(db);
  const std::set<uint64_t> done = ReadDonePairs(db);
  std::vector<std::string> problems;
  int foreign_keypoints = 0;
  std::string example;
  for (const ImageRow& image : images) {
    if (db.NumKeypoints(image.image_id) > 0 && ours.count(image.image_id) == 0) {
      if (foreign_keypoints++ == 0) example = image.name;
    }
  }
  if (foreign_keypoints > 0) {
    problems.push_back(std::to_string(foreign_keypoints) +
                       " image(s) already have keypoints this tool did not write (e.g. '" +
                       example + "', perhaps from colmap feature_extractor)");
  }
  int64_t foreign_pairs = 0;
  for (const uint64_t pair : db.PairIdsWithMatches()) foreign_pairs += done.count(pair) == 0;
  for (const uint64_t pair : db.PairIdsWithTwoViewGeometry()) {
    foreign_pairs += done.count(pair) == 0 &&
                     !db.HasMatches(ImagesOfPair(pair).first, ImagesOfPair(pair).second);
  }
  if (foreign_pairs > 0) {
    problems.push_back(std::to_string(foreign_pairs) +
                       " image pair(s) already have matches this tool did not write");
  }
  const auto previous = settings.find("fingerprint");
  if (previous != settings.end() && previous->second != fingerprint) {
    problems.push_back("it was matched with other settings (" + previous->second + "; now " +
                       fingerprint + ")");
  }
  return problems;
}

// The message of CheckRows, or "" if the rows are sound.
std::string DamagedRows(const ColmapDatabase& db) {
  try {
    db.CheckRows();
  } catch (const DatabaseError& e) {
    return e.what();
  }
  return "";
}

// Refuses to touch keypoints or matches that another tool wrote, or damaged rows, unless
// --overwrite; with it, clears everything this tool will rewrite. Runs before any work, in one
// transaction.
void CheckOrClearExistingData(ColmapDatabase& db, const std::vector<ImageRow>& images,
                              const std::string& fingerprint, bool overwrite) {
  const std::vector<std::string> problems = ExistingDataProblems(db, images, fingerprint);
  const std::string damaged = DamagedRows(db);
  if (problems.empty() && damaged.empty()) return;
  if (!overwrite) {
    if (!damaged.empty()) throw DatabaseError(damaged);
    std::string message = "database '" + db.path() + "': ";
    for (size_t i = 0; i < problems.size(); ++i) message += (i ? "; " : "") + problems[i];
    throw DatabaseError(message + ". Nothing was changed; pass --overwrite to replace them.");
  }
  auto transaction = db.BeginTransaction();
  CreateSideTables(db);
  db.ClearAllMatches();
  db.Execute("DELETE FROM keypoints; DELETE FROM descriptors;");
  db.Execute(
      "DELETE FROM loflat_pairs; DELETE FROM loflat_keypoint_cells; "
      "DELETE FROM loflat_settings;");
  transaction.Commit();
}

std::vector<ImagePair> SelectPairs(const std::string& spec_text,
                                   const std::vector<ImageRow>& images, PairMatchSource& source,
                                   std::ostream& log) {
  const int n = static_cast<int>(images.size());
  const std::string resolved = spec_text == "auto" ? AutoPairsSpec(n) : spec_text;
  const PairsSpec spec = ParsePairsSpec(resolved);
  switch (spec.kind) {
    case PairsSpec::Kind::kExhaustive:
      return ExhaustivePairs(n);
    case PairsSpec::Kind::kSequential:
      return SequentialPairs(n, spec.overlap, spec.quadratic_overlap);
    case PairsSpec::Kind::kFile: {
      std::vector<std::string> names;
      for (const ImageRow& image : images) names.push_back(image.name);
      return ReadPairList(spec.path, names);
    }
    case PairsSpec::Kind::kRetrieval: {
      ProgressLine progress("retrieval descriptors", n, "images", log);
      Eigen::MatrixXf descriptors;
      for (int i = 0; i < n; ++i) {
        const std::vector<float> d = source.GlobalDescriptor(i);
        if (d.empty()) throw std::runtime_error("the matcher gives no retrieval descriptors");
        if (i == 0) descriptors.resize(n, static_cast<Eigen::Index>(d.size()));
        descriptors.row(i) = Eigen::Map<const Eigen::RowVectorXf>(d.data(), d.size());
        progress.Update(i + 1);
      }
      progress.Finish();
      return RetrievalPairs(descriptors, std::min(spec.num_neighbors, n - 1));
    }
  }
  throw std::logic_error("unhandled pairs kind");
}

}  // namespace

std::vector<ImagePair> SelectMatchPairs(const std::string& spec_text,
                                        const std::vector<ImageRow>& images,
                                        PairMatchSource& source, std::ostream& log) {
  return OrderPairsForCache(SelectPairs(spec_text, images, source, log),
                            static_cast<int>(images.size()), source.CacheCapacityImages());
}

void CheckExistingData(ColmapDatabase& db, const std::vector<ImageRow>& images,
                       const std::string& fingerprint, bool overwrite) {
  if (overwrite) return;  // everything this tool rewrites is cleared first
  const std::string damaged = DamagedRows(db);
  if (!damaged.empty()) throw DatabaseError(damaged);
  const std::vector<std::string> problems = ExistingDataProblems(db, images, fingerprint);
  if (problems.empty()) return;
  std::string message = "database '" + db.path() + "': ";
  for (size_t i = 0; i < problems.size(); ++i) message += (i ? "; " : "") + problems[i];
  throw DatabaseError(message + ". Nothing was changed; pass --overwrite to replace them.");
}

VerifyMode ParseVerifyMode(const std::string& text) {
  if (text == "builtin") return VerifyMode::kBuiltin;
  if (text == "colmap") return VerifyMode::kColmap;
  throw std::invalid_argument("--verify must be builtin or colmap, not '" + text + "'");
}

std::string AutoPairsSpec(int num_images) {
  return num_images <= 60 ? "exhaustive" : "retrieval:30";
}

namespace {

// A pair matched and merged, not yet verified or written.
struct PendingPair {
  ImagePair pair;
  IndexPairs matches;
  std::vector<PointMatch> kept;  // raw positions of the kept matches, for verification
};

// One run of MatchIntoDatabase, phase by phase as COLMAP's matching controllers: Plan selects
// the pairs still to do and restores the merger, then each batch is matched (MatchBatch),
// verified (VerifyBatch) and written in one transaction (WriteBatch); Summarize reads the figures
// of the whole database. A batch is either written completely or not at all, so an interrupted
// run resumes from its last committed batch.
class MatchRun {
 public:
  MatchRun(ColmapDatabase& db, const std::vector<ImageRow>& images, PairMatchSource& source,
           const ColmapMatchOptions& options, std::ostream& log)
      : db_(db), images_(images), source_(source), options_(options), log_(log) {}

  // Checks or clears the existing data, selects and orders the pairs, records the fingerprint
  // and restores the merger. Returns the pairs that no earlier run wrote.
  std::vector<ImagePair> Plan(ColmapMatchSummary& summary) {
    CheckOrClearExistingData(db_, images_, source_.Fingerprint(), options_.overwrite);
    for (const CameraRow& camera : db_.ReadCameras()) cameras_[camera.camera_id] = camera;
    const std::vector<ImagePair> all_pairs =
        options_.ordered_pairs ? *options_.ordered_pairs
                               : SelectMatchPairs(options_.pairs, images_, source_, log_);
    summary.pairs_total = static_cast<int64_t>(all_pairs.size());
    {
      auto transaction = db_.BeginTransaction();
      CreateSideTables(db_);
      WriteSetting(db_, "fingerprint", source_.Fingerprint());
      transaction.Commit();
    }
    const std::set<uint64_t> done = ReadDonePairs(db_);
    RestoreMerger(db_, merger_);
    std::vector<ImagePair> todo;
    for (const ImagePair& p : all_pairs) {
      if (done.count(PairId(IdOf(p.a), IdOf(p.b))) == 0) todo.push_back(p);
    }
    summary.pairs_from_earlier_run = summary.pairs_total - static_cast<int64_t>(todo.size());
    if (summary.pairs_from_earlier_run > 0) {
      log_ << "resuming: " << summary.pairs_from_earlier_run << " of " << summary.pairs_total
           << " pairs were written by an earlier run\n";
    }
    return todo;
  }

  // Matches `pairs` with the source and merges their keypoints (merging counts as database time).
  std::vector<PendingPair> MatchBatch(const std::vector<ImagePair>& pairs) {
    std::vector<PendingPair> batch;
    for (const ImagePair& p : pairs) {
      SetCellSize(p.a);
      SetCellSize(p.b);
      const std::vector<PointMatch> raw = source_.Match(p.a, p.b);
      const auto merge_start = Clock::now();
      PendingPair pending{p, {}, {}};
      std::vector<uint32_t> kept_rows;
      pending.matches = merger_.AddPair(IdOf(p.a), IdOf(p.b), raw, &kept_rows);
      for (const uint32_t row : kept_rows) pending.kept.push_back(raw[row]);
      merge_write_seconds_ += SecondsSince(merge_start);
      batch.push_back(std::move(pending));
    }
    return batch;
  }

  // With --verify builtin: the two-view geometry of each pair, verified on the raw sub-pixel
  // positions in COLMAP's convention; otherwise none (colmap verifies after the last batch).
  std::vector<TwoViewGeometryRow> VerifyBatch(const std::vector<PendingPair>& batch) {
    const auto verify_start = Clock::now();
    std::vector<TwoViewGeometryRow> geometries(batch.size());
    if (options_.verify == VerifyMode::kBuiltin) {
      for (size_t k = 0; k < batch.size(); ++k) geometries[k] = Verify(batch[k]);
    }
    verify_seconds_ += SecondsSince(verify_start);
    return geometries;
  }

  // Writes the batch's keypoints, matches, geometries, pair records and merger states in one
  // transaction, then reports progress and calls options.after_batch.
  void WriteBatch(const std::vector<PendingPair>& batch,
                  const std::vector<TwoViewGeometryRow>& geometries, ColmapMatchSummary& summary,
                  ProgressLine& progress) {
    const auto write_start = Clock::now();
    std::set<image_t> touched;
    for (const PendingPair& pending : batch) {
      touched.insert(IdOf(pending.pair.a));
      touched.insert(IdOf(pending.pair.b));
    }
    auto transaction = db_.BeginTransaction();
    // Keypoints first, once per image of the batch (the merger holds them after all its pairs):
    // the matches are checked against their counts.
    for (const image_t image : touched) db_.WriteKeypoints(image, merger_.Keypoints(image));
    for (size_t k = 0; k < batch.size(); ++k) WritePair(batch[k], geometries[k]);
    for (const image_t image : touched) WriteMergerState(db_, merger_, image);
    transaction.Commit();
    merge_write_seconds_ += SecondsSince(write_start);
    ++batches_;
    summary.pairs_matched_now += static_cast<int64_t>(batch.size());
    progress.Update(
        summary.pairs_matched_now,
        std::to_string(summary.pairs_matched_now ? matches_now_ / summary.pairs_matched_now : 0) +
            " matches/pair",
        summary.pairs_from_earlier_run);
    if (options_.after_batch) options_.after_batch(batches_);
  }

  // With --verify colmap: matches_importer on every matched pair without a geometry.
  void VerifyWithColmapIfAsked() {
    if (options_.verify != VerifyMode::kColmap) return;
    const auto verify_start = Clock::now();
    VerifyWithColmap(db_, images_, options_.colmap, options_.threads, options_.verification, log_);
    verify_seconds_ += SecondsSince(verify_start);
  }

  // The figures over the whole database (this run and earlier ones) and the times.
  void Summarize(ColmapMatchSummary& summary) {
    int64_t keypoints = 0;
    for (const ImageRow& image : images_) {
      keypoints += std::max<int64_t>(0, db_.NumKeypoints(image.image_id));
    }
    summary.mean_keypoints_per_image = static_cast<double>(keypoints) / images_.size();
    const PairRecordTotals records = ReadPairRecordTotals(db_);
    summary.mean_matches_per_pair =
        records.pairs ? static_cast<double>(records.matches) / records.pairs : 0;
    SqliteStatement statement(db_.handle(),
                              "SELECT count(*), sum(rows) FROM two_view_geometries WHERE rows > 0");
    statement.Step();
    summary.verified_pairs = statement.ColumnInt64(0);
    const int64_t inliers = statement.ColumnInt64(1);
    summary.mean_inliers_per_pair =
        summary.pairs_total ? static_cast<double>(inliers) / summary.pairs_total : 0;
    summary.seconds_images = source_.ImageSeconds();
    summary.seconds_pairs = source_.PairSeconds();
    summary.seconds_merge_and_write = merge_write_seconds_;
    summary.seconds_verification = verify_seconds_;
  }

 private:
  image_t IdOf(int index) const { return images_[index].image_id; }

  // The keypoint cell of image `index`, unless it was restored (it keeps the cell it was merged
  // with).
  void SetCellSize(int index) {
    const image_t id = IdOf(index);
    if (merger_.CellSize(id) > 0) return;
    merger_.SetCellSize(id,
                        options_.cell_px > 0 ? options_.cell_px : 2.0 * source_.PixelScale(index));
  }

  TwoViewGeometryRow Verify(const PendingPair& pending) const {
    std::vector<std::array<float, 2>> pa, pb;
    for (const PointMatch& m : pending.kept) {
      pa.push_back({m.x0 + 0.5f, m.y0 + 0.5f});
      pb.push_back({m.x1 + 0.5f, m.y1 + 0.5f});
    }
    const VerifiedGeometry verified = VerifyTwoView(
        pa, pb, IntrinsicsOf(cameras_.at(images_[pending.pair.a].camera_id)),
        IntrinsicsOf(cameras_.at(images_[pending.pair.b].camera_id)), options_.verification);
    TwoViewGeometryRow row;
    row.config = verified.config;
    for (const uint32_t i : verified.inlier_indices) row.inliers.push_back(pending.matches[i]);
    row.F = verified.F;
    row.E = verified.E;
    row.H = verified.H;
    row.qvec = verified.qvec;
    row.tvec = verified.tvec;
    return row;
  }

  // One pair's matches, geometry (builtin verification) and record, inside WriteBatch's
  // transaction.
  void WritePair(const PendingPair& pending, const TwoViewGeometryRow& geometry) {
    const image_t a = IdOf(pending.pair.a), b = IdOf(pending.pair.b);
    if (!pending.matches.empty()) db_.WriteMatches(a, b, pending.matches);
    int64_t inliers = 0;
    if (options_.verify == VerifyMode::kBuiltin) {
      db_.WriteTwoViewGeometry(a, b, geometry);
      inliers = static_cast<int64_t>(geometry.inliers.size());
    }
    WritePairRecord(db_, a, b, static_cast<int64_t>(pending.matches.size()), inliers);
    matches_now_ += static_cast<int64_t>(pending.matches.size());
  }

  ColmapDatabase& db_;
  const std::vector<ImageRow>& images_;
  PairMatchSource& source_;
  const ColmapMatchOptions& options_;
  std::ostream& log_;
  std::map<camera_t, CameraRow> cameras_;
  KeypointMerger merger_;
  double merge_write_seconds_ = 0, verify_seconds_ = 0;
  int64_t batches_ = 0, matches_now_ = 0;
};

}  // namespace

ColmapMatchSummary MatchIntoDatabase(ColmapDatabase& db, const std::vector<ImageRow>& images,
                                     PairMatchSource& source, const ColmapMatchOptions& options,
                                     std::ostream& log) {
  const auto start = Clock::now();
  if (images.size() < 2) {
    throw std::runtime_error("database '" + db.path() + "' lists " + std::to_string(images.size()) +
                             " image(s); at least 2 are needed");
  }
  if (options.batch_pairs < 1) throw std::invalid_argument("batch_pairs must be positive");
  if (options.ordered_pairs) {
    for (const ImagePair& p : *options.ordered_pairs) {
      if (p.a >= p.b || p.b >= images.size()) {
        throw std::invalid_argument("pair (" + std::to_string(p.a) + ", " + std::to_string(p.b) +
                                    ") is not a pair of the " + std::to_string(images.size()) +
                                    " images of database '" + db.path() + "'");
      }
    }
  }
  ColmapMatchSummary summary;
  summary.images = static_cast<int>(images.size());
  MatchRun run(db, images, source, options, log);
  const std::vector<ImagePair> todo = run.Plan(summary);
  ProgressLine progress("matching", summary.pairs_total, "pairs", log);
  for (size_t begin = 0; begin < todo.size(); begin += options.batch_pairs) {
    const size_t end = std::min(todo.size(), begin + options.batch_pairs);
    const std::vector<PendingPair> batch =
        run.MatchBatch(std::vector<ImagePair>(todo.begin() + begin, todo.begin() + end));
    run.WriteBatch(batch, run.VerifyBatch(batch), summary, progress);
  }
  progress.Finish();
  run.VerifyWithColmapIfAsked();
  run.Summarize(summary);
  summary.seconds_total = SecondsSince(start);
  return summary;
}

std::string FormatSummary(const ColmapMatchSummary& s) {
  char text[1024];
  std::snprintf(text, sizeof(text),
                "images %d | pairs %lld (%lld matched now, %lld from an earlier run), %lld "
                "verified | keypoints/image %.0f | matches/pair %.0f | inliers/pair %.0f\n"
                "time: features %.1f s, pair matching %.1f s, merging+database %.1f s, "
                "verification %.1f s, total %.1f s",
                s.images, static_cast<long long>(s.pairs_total),
                static_cast<long long>(s.pairs_matched_now),
                static_cast<long long>(s.pairs_from_earlier_run),
                static_cast<long long>(s.verified_pairs), s.mean_keypoints_per_image,
                s.mean_matches_per_pair, s.mean_inliers_per_pair, s.seconds_images, s.seconds_pairs,
                s.seconds_merge_and_write, s.seconds_verification, s.seconds_total);
  return text;
}

}  // namespace loflat
