// The side tables loflat_colmap_match keeps in a COLMAP database (COLMAP never reads them):
// `loflat_settings` records what produced the matches, `loflat_pairs` the pairs already written,
// `loflat_keypoint_cells` the keypoint merger's state per image. Callers write them in the same
// transaction as the COLMAP rows they describe, so a rerun resumes exactly.
#pragma once

#include <cstdint>
#include <map>
#include <set>
#include <string>

#include "colmap/colmap_database.h"
#include "colmap/keypoint_merging.h"

namespace loflat {

// Creates the three tables if they are missing.
void CreateSideTables(ColmapDatabase& db);

// key -> value of loflat_settings; empty if the table does not exist.
std::map<std::string, std::string> ReadSettings(ColmapDatabase& db);
void WriteSetting(ColmapDatabase& db, const std::string& key, const std::string& value);

// Pair ids recorded in loflat_pairs; empty if the table does not exist.
std::set<uint64_t> ReadDonePairs(ColmapDatabase& db);
// Records pair (a, b) as written, with its match and inlier counts.
void WritePairRecord(ColmapDatabase& db, image_t a, image_t b, int64_t matches, int64_t inliers);

// The recorded pairs and the sum of their match counts (the table must exist).
struct PairRecordTotals {
  int64_t pairs = 0;
  int64_t matches = 0;
};
PairRecordTotals ReadPairRecordTotals(ColmapDatabase& db);

// Images with a recorded merger state; empty if the table does not exist.
std::set<image_t> ImagesWithMergerState(ColmapDatabase& db);
// Restores every recorded image into `merger`; throws DatabaseError naming the image if a state
// is corrupt.
void RestoreMerger(ColmapDatabase& db, KeypointMerger& merger);
void WriteMergerState(ColmapDatabase& db, const KeypointMerger& merger, image_t image);

}  // namespace loflat
