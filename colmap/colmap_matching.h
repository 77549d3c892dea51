// The database side of loflat_colmap_match: pairs -> matches -> per-image keypoints merged
// across pairs -> verified two-view geometries, written into a COLMAP database (3.8 to 3.13) in
// transactions of a few pairs, resumable after an interruption.
//
// Side tables (ignored by COLMAP; colmap/match_side_tables.h) make a rerun resume exactly:
// `loflat_settings` records what produced the matches, `loflat_pairs` the pairs already written,
// `loflat_keypoint_cells` the keypoint merger's state per image. They are written in the same
// transaction as the COLMAP rows they describe, so the database is consistent after any
// interruption.
#pragma once

#include <functional>
#include <iosfwd>
#include <optional>
#include <string>
#include <vector>

#include "colmap/colmap_database.h"
#include "colmap/geometric_verification.h"
#include "colmap/pair_match_source.h"
#include "colmap/pair_selection.h"

namespace loflat {

enum class VerifyMode { kBuiltin, kColmap };
VerifyMode ParseVerifyMode(const std::string& text);  // "builtin" | "colmap"

struct ColmapMatchOptions {
  std::string pairs = "auto";  // ParsePairsSpec, plus "auto" (see AutoPairsSpec)
  // Keypoint cell in original-image pixels; <= 0: two matching-resolution pixels.
  double cell_px = 0.0;
  VerifyMode verify = VerifyMode::kBuiltin;
  VerificationOptions verification;
  int threads = 0;                // colmap matches_importer threads (<= 0: all)
  bool overwrite = false;         // replace keypoints/matches this tool did not write
  int batch_pairs = 8;            // pairs per transaction
  std::string image_path;         // for the pair list and messages
  std::string colmap = "colmap";  // the colmap binary (--verify colmap)
  // The pairs to match, in this order, instead of selecting them by `pairs` (a shard merge gives
  // the plan's pairs, which SelectMatchPairs ordered as an unsharded run orders them).
  std::optional<std::vector<ImagePair>> ordered_pairs;
  // Called after each committed batch with the number of batches committed in this run; a
  // test throws from it to simulate a kill.
  std::function<void(int64_t)> after_batch;
};

// The default pairs: "exhaustive" up to 60 images (1770 pairs), "retrieval:30" beyond.
std::string AutoPairsSpec(int num_images);

struct ColmapMatchSummary {
  int images = 0;
  int64_t pairs_total = 0, pairs_matched_now = 0, pairs_from_earlier_run = 0;
  int64_t verified_pairs = 0;  // pairs whose two-view geometry has >= min inliers
  double mean_keypoints_per_image = 0, mean_matches_per_pair = 0, mean_inliers_per_pair = 0;
  double seconds_images = 0, seconds_pairs = 0, seconds_merge_and_write = 0,
         seconds_verification = 0, seconds_total = 0;
};

// The pairs `spec_text` ("auto" or a ParsePairsSpec spec) selects among `images` (retrieval
// descriptors from `source`, with a progress line on `log`), in the order MatchIntoDatabase
// matches them (OrderPairsForCache for the source's feature cache).
std::vector<ImagePair> SelectMatchPairs(const std::string& spec_text,
                                        const std::vector<ImageRow>& images,
                                        PairMatchSource& source, std::ostream& log);

// The checks MatchIntoDatabase makes before writing, for a caller that must refuse before its
// own writes: without `overwrite`, throws DatabaseError (naming the database, table and rows)
// if the rows are damaged (ColmapDatabase::CheckRows), if `images` have keypoints or matches
// another tool wrote, or if the database was matched with another `fingerprint`. Writes nothing.
void CheckExistingData(ColmapDatabase& db, const std::vector<ImageRow>& images,
                       const std::string& fingerprint, bool overwrite);

// Matches every selected pair of the database's images with `source` (image i of the source is
// database_images[i]) and writes keypoints, matches and two-view geometries. Throws
// DatabaseError / std::runtime_error with a message naming the database or the fault; nothing
// of a failed batch is written.
ColmapMatchSummary MatchIntoDatabase(ColmapDatabase& database,
                                     const std::vector<ImageRow>& database_images,
                                     PairMatchSource& source, const ColmapMatchOptions& options,
                                     std::ostream& log);

std::string FormatSummary(const ColmapMatchSummary& summary);

}  // namespace loflat
