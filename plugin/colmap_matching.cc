#include "plugin/colmap_matching.h"

#include <sqlite3.h>

#include <Eigen/Core>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <ostream>
#include <set>
#include <sstream>
#include <stdexcept>

#include "common/progress.h"
#include "common/subprocess.h"
#include "plugin/camera_models.h"
#include "plugin/keypoint_merging.h"
#include "plugin/sqlite_statement.h"

namespace loflat {

namespace {

using Clock = std::chrono::steady_clock;

double SecondsSince(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

// The side tables; COLMAP never reads them.
void CreateSideTables(ColmapDatabase& db) {
  db.Execute(
      "CREATE TABLE IF NOT EXISTS loflat_settings (key TEXT PRIMARY KEY NOT NULL, value TEXT);"
      "CREATE TABLE IF NOT EXISTS loflat_pairs (pair_id INTEGER PRIMARY KEY NOT NULL, "
      "matches INTEGER NOT NULL, inliers INTEGER NOT NULL);"
      "CREATE TABLE IF NOT EXISTS loflat_keypoint_cells (image_id INTEGER PRIMARY KEY NOT NULL, "
      "data BLOB NOT NULL);");
}

bool TableExists(ColmapDatabase& db, const std::string& table) {
  SqliteStatement statement(db.handle(),
                            "SELECT count(*) FROM sqlite_master WHERE type='table' AND name=?");
  statement.BindText(1, table);
  statement.Step();
  return statement.ColumnInt64(0) > 0;
}

std::map<std::string, std::string> ReadSettings(ColmapDatabase& db) {
  std::map<std::string, std::string> settings;
  if (!TableExists(db, "loflat_settings")) return settings;
  SqliteStatement statement(db.handle(), "SELECT key, value FROM loflat_settings");
  while (statement.Step()) settings[statement.ColumnText(0)] = statement.ColumnText(1);
  return settings;
}

void WriteSetting(ColmapDatabase& db, const std::string& key, const std::string& value) {
  SqliteStatement statement(db.handle(),
                            "INSERT OR REPLACE INTO loflat_settings (key, value) VALUES (?, ?)");
  statement.BindText(1, key);
  statement.BindText(2, value);
  statement.Run();
}

std::set<uint64_t> ReadDonePairs(ColmapDatabase& db) {
  std::set<uint64_t> done;
  if (!TableExists(db, "loflat_pairs")) return done;
  SqliteStatement statement(db.handle(), "SELECT pair_id FROM loflat_pairs");
  while (statement.Step()) done.insert(static_cast<uint64_t>(statement.ColumnInt64(0)));
  return done;
}

std::set<image_t> ImagesWithMergerState(ColmapDatabase& db) {
  std::set<image_t> images;
  if (!TableExists(db, "loflat_keypoint_cells")) return images;
  SqliteStatement statement(db.handle(), "SELECT image_id FROM loflat_keypoint_cells");
  while (statement.Step()) images.insert(static_cast<image_t>(statement.ColumnInt64(0)));
  return images;
}

void RestoreMerger(ColmapDatabase& db, KeypointMerger& merger) {
  SqliteStatement statement(db.handle(), "SELECT image_id, data FROM loflat_keypoint_cells");
  while (statement.Step()) {
    const auto image = static_cast<image_t>(statement.ColumnInt64(0));
    try {
      merger.RestoreImage(image, statement.ColumnBlob(1));
    } catch (const std::exception& e) {
      throw DatabaseError("database '" + db.path() + "': keypoint state of image " +
                          std::to_string(image) + " is corrupt (" + e.what() +
                          "); rerun with --overwrite");
    }
  }
}

void WriteMergerState(ColmapDatabase& db, const KeypointMerger& merger, image_t image) {
  SqliteStatement statement(
      db.handle(), "INSERT OR REPLACE INTO loflat_keypoint_cells (image_id, data) VALUES (?, ?)");
  statement.BindInt64(1, image);
  const std::vector<uint8_t> blob = merger.SerializeImage(image);
  statement.BindBlob(2, blob.data(), blob.size());
  statement.Run();
}

void WritePairRecord(ColmapDatabase& db, image_t a, image_t b, int64_t matches, int64_t inliers) {
  SqliteStatement statement(
      db.handle(),
      "INSERT OR REPLACE INTO loflat_pairs (pair_id, matches, inliers) VALUES (?, ?, ?)");
  statement.BindInt64(1, static_cast<int64_t>(PairId(a, b)));
  statement.BindInt64(2, matches);
  statement.BindInt64(3, inliers);
  statement.Run();
}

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

struct PendingPair {
  ImagePair pair;
  IndexPairs matches;
  std::vector<PairMatch> kept;  // raw positions of the kept matches, for verification
};

// Runs `colmap matches_importer --match_type pairs` on every pair that has matches and no
// two-view geometry yet (COLMAP skips the others, so this resumes too).
void VerifyWithColmap(ColmapDatabase& db, const std::vector<ImageRow>& images,
                      const ColmapMatchOptions& options, std::ostream& log) {
  std::map<image_t, std::string> names;
  for (const ImageRow& image : images) names[image.image_id] = image.name;
  const std::string list_path = db.path() + ".loflat_pairs.txt";
  {
    std::ofstream list(list_path);
    if (!list) throw std::runtime_error("cannot write pair list '" + list_path + "'");
    for (const uint64_t pair : db.PairIdsWithMatches()) {
      const auto [a, b] = ImagesOfPair(pair);
      const std::string& na = names.at(a);
      const std::string& nb = names.at(b);
      if (na.find(' ') != std::string::npos || nb.find(' ') != std::string::npos) {
        throw std::runtime_error("image name with a space ('" +
                                 (na.find(' ') != std::string::npos ? na : nb) +
                                 "'): colmap's pair lists cannot hold it; use --verify builtin");
      }
      list << na << ' ' << nb << '\n';
    }
  }
  const int threads = options.threads > 0 ? options.threads : -1;
  const VerificationOptions& v = options.verification;
  const std::vector<std::string> command = {options.colmap,
                                            "matches_importer",
                                            "--database_path",
                                            db.path(),
                                            "--match_list_path",
                                            list_path,
                                            "--match_type",
                                            "pairs",
                                            "--SiftMatching.use_gpu",
                                            "0",
                                            "--SiftMatching.num_threads",
                                            std::to_string(threads),
                                            "--SiftMatching.max_error",
                                            std::to_string(v.max_error_px),
                                            "--SiftMatching.confidence",
                                            std::to_string(v.confidence),
                                            "--SiftMatching.max_num_trials",
                                            std::to_string(v.max_iterations),
                                            "--SiftMatching.min_inlier_ratio",
                                            std::to_string(v.min_inlier_ratio),
                                            "--SiftMatching.min_num_inliers",
                                            std::to_string(v.min_num_inliers)};
  log << "verification: " << CommandString(command) << "\n";
  const ProcessResult result = RunProcess(command, db.path() + ".loflat_colmap.log");
  if (result.exit_code != 0) {
    throw std::runtime_error("colmap matches_importer failed (exit " +
                             std::to_string(result.exit_code) + "); its output is in '" +
                             db.path() + ".loflat_colmap.log'");
  }
}

}  // namespace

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

ColmapMatchSummary MatchIntoDatabase(ColmapDatabase& db, const std::vector<ImageRow>& images,
                                     PairMatchSource& source, const ColmapMatchOptions& options,
                                     std::ostream& log) {
  const auto start = Clock::now();
  if (images.size() < 2) {
    throw std::runtime_error("database '" + db.path() + "' lists " + std::to_string(images.size()) +
                             " image(s); at least 2 are needed");
  }
  if (options.batch_pairs < 1) throw std::invalid_argument("batch_pairs must be positive");
  ColmapMatchSummary summary;
  summary.images = static_cast<int>(images.size());

  CheckOrClearExistingData(db, images, source.Fingerprint(), options.overwrite);
  std::map<camera_t, CameraRow> cameras;
  for (const CameraRow& camera : db.ReadCameras()) cameras[camera.camera_id] = camera;

  const std::vector<ImagePair> all_pairs =
      OrderPairsForCache(SelectPairs(options.pairs, images, source, log),
                         static_cast<int>(images.size()), source.CacheCapacityImages());
  summary.pairs_total = static_cast<int64_t>(all_pairs.size());

  {
    auto transaction = db.BeginTransaction();
    CreateSideTables(db);
    WriteSetting(db, "fingerprint", source.Fingerprint());
    transaction.Commit();
  }
  const std::set<uint64_t> done = ReadDonePairs(db);
  KeypointMerger merger;
  RestoreMerger(db, merger);

  std::vector<ImagePair> todo;
  for (const ImagePair& p : all_pairs) {
    if (done.count(PairId(images[p.a].image_id, images[p.b].image_id)) == 0) todo.push_back(p);
  }
  summary.pairs_from_earlier_run = summary.pairs_total - static_cast<int64_t>(todo.size());
  if (summary.pairs_from_earlier_run > 0) {
    log << "resuming: " << summary.pairs_from_earlier_run << " of " << summary.pairs_total
        << " pairs were written by an earlier run\n";
  }

  auto cell_of = [&](int index) {
    const image_t id = images[index].image_id;
    if (merger.CellSize(id) > 0) return;  // restored: keep the cell it was merged with
    merger.SetCellSize(id, options.cell_px > 0 ? options.cell_px : 2.0 * source.PixelScale(index));
  };

  ProgressLine progress("matching", summary.pairs_total, "pairs", log);
  double merge_write_seconds = 0, verify_seconds = 0;
  int64_t batches = 0, matches_now = 0;
  for (size_t begin = 0; begin < todo.size(); begin += options.batch_pairs) {
    const size_t end = std::min(todo.size(), begin + options.batch_pairs);
    std::vector<PendingPair> batch;
    for (size_t k = begin; k < end; ++k) {
      const ImagePair& p = todo[k];
      cell_of(p.a);
      cell_of(p.b);
      std::vector<PairMatch> raw = source.Match(p.a, p.b);
      const auto merge_start = Clock::now();
      PendingPair pending{p, {}, {}};
      std::vector<uint32_t> kept_rows;
      pending.matches = merger.AddPair(images[p.a].image_id, images[p.b].image_id, raw, &kept_rows);
      for (const uint32_t row : kept_rows) pending.kept.push_back(raw[row]);
      merge_write_seconds += SecondsSince(merge_start);
      batch.push_back(std::move(pending));
    }

    // Verification on the raw sub-pixel positions in COLMAP's convention.
    const auto verify_start = Clock::now();
    std::vector<TwoViewGeometryRow> geometries(batch.size());
    if (options.verify == VerifyMode::kBuiltin) {
      for (size_t k = 0; k < batch.size(); ++k) {
        const PendingPair& pending = batch[k];
        std::vector<std::array<float, 2>> pa, pb;
        for (const PairMatch& m : pending.kept) {
          pa.push_back({m.xa + 0.5f, m.ya + 0.5f});
          pb.push_back({m.xb + 0.5f, m.yb + 0.5f});
        }
        const VerifiedGeometry verified = VerifyTwoView(
            pa, pb, IntrinsicsOf(cameras.at(images[pending.pair.a].camera_id)),
            IntrinsicsOf(cameras.at(images[pending.pair.b].camera_id)), options.verification);
        TwoViewGeometryRow& row = geometries[k];
        row.config = verified.config;
        for (const uint32_t i : verified.inlier_indices) row.inliers.push_back(pending.matches[i]);
        row.F = verified.F;
        row.E = verified.E;
        row.H = verified.H;
        row.qvec = verified.qvec;
        row.tvec = verified.tvec;
      }
    }
    verify_seconds += SecondsSince(verify_start);

    const auto write_start = Clock::now();
    std::set<image_t> touched;
    for (const PendingPair& pending : batch) {
      touched.insert(images[pending.pair.a].image_id);
      touched.insert(images[pending.pair.b].image_id);
    }
    auto transaction = db.BeginTransaction();
    // Keypoints first, once per image of the batch (the merger holds them after all its pairs):
    // the matches are checked against their counts.
    for (const image_t image : touched) db.WriteKeypoints(image, merger.Keypoints(image));
    for (size_t k = 0; k < batch.size(); ++k) {
      const PendingPair& pending = batch[k];
      const image_t a = images[pending.pair.a].image_id, b = images[pending.pair.b].image_id;
      if (!pending.matches.empty()) db.WriteMatches(a, b, pending.matches);
      int64_t inliers = 0;
      if (options.verify == VerifyMode::kBuiltin) {
        db.WriteTwoViewGeometry(a, b, geometries[k]);
        inliers = static_cast<int64_t>(geometries[k].inliers.size());
        summary.verified_pairs += inliers > 0;
      }
      WritePairRecord(db, a, b, static_cast<int64_t>(pending.matches.size()), inliers);
      matches_now += static_cast<int64_t>(pending.matches.size());
    }
    for (const image_t image : touched) WriteMergerState(db, merger, image);
    transaction.Commit();
    merge_write_seconds += SecondsSince(write_start);
    ++batches;
    summary.pairs_matched_now += static_cast<int64_t>(batch.size());
    progress.Update(
        summary.pairs_matched_now,
        std::to_string(summary.pairs_matched_now ? matches_now / summary.pairs_matched_now : 0) +
            " matches/pair",
        summary.pairs_from_earlier_run);
    if (options.after_batch) options.after_batch(batches);
  }
  progress.Finish();

  if (options.verify == VerifyMode::kColmap) {
    const auto verify_start = Clock::now();
    VerifyWithColmap(db, images, options, log);
    verify_seconds += SecondsSince(verify_start);
  }

  // Figures over the whole database (this run and earlier ones).
  int64_t keypoints = 0;
  for (const ImageRow& image : images)
    keypoints += std::max<int64_t>(0, db.NumKeypoints(image.image_id));
  summary.mean_keypoints_per_image = static_cast<double>(keypoints) / images.size();
  {
    SqliteStatement statement(db.handle(), "SELECT count(*), sum(matches) FROM loflat_pairs");
    statement.Step();
    const int64_t pairs = statement.ColumnInt64(0);
    summary.mean_matches_per_pair =
        pairs ? static_cast<double>(statement.ColumnInt64(1)) / pairs : 0;
  }
  int64_t geometry_pairs = 0, inliers = 0;
  {
    SqliteStatement statement(db.handle(),
                              "SELECT count(*), sum(rows) FROM two_view_geometries WHERE rows > 0");
    statement.Step();
    geometry_pairs = statement.ColumnInt64(0);
    inliers = statement.ColumnInt64(1);
  }
  summary.verified_pairs = geometry_pairs;
  summary.mean_inliers_per_pair =
      summary.pairs_total ? static_cast<double>(inliers) / summary.pairs_total : 0;
  summary.seconds_images = source.ImageSeconds();
  summary.seconds_pairs = source.PairSeconds();
  summary.seconds_merge_and_write = merge_write_seconds;
  summary.seconds_verification = verify_seconds;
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
