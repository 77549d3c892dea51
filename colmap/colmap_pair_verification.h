// --verify colmap: the database's matched pairs verified by `colmap matches_importer --match_type
// pairs`, which skips pairs that already have a two-view geometry (so a rerun resumes too).
#pragma once

#include <iosfwd>
#include <optional>
#include <string>
#include <vector>

#include "colmap/colmap_database.h"
#include "colmap/database_schema_release.h"
#include "colmap/geometric_verification.h"

namespace loflat {

// The option groups of matches_importer: SiftMatching.* for both in COLMAP 3.8;
// TwoViewGeometry.max_error etc. from 3.9; FeatureMatching.use_gpu/num_threads from 3.13.
struct MatchesImporterOptionNames {
  std::string matching = "SiftMatching";      // use_gpu, num_threads
  std::string verification = "SiftMatching";  // max_error, confidence, ... min_num_inliers
};

// The names of `release` (nullopt: 3.8's).
MatchesImporterOptionNames OptionNamesOfRelease(const std::optional<ColmapRelease>& release);

// The matches_importer command line on the CPU with the verification settings; `threads` <= 0
// means all cores (COLMAP's -1).
std::vector<std::string> MatchesImporterCommand(const std::string& colmap,
                                                const std::string& database_path,
                                                const std::string& list_path, int threads,
                                                const VerificationOptions& verification,
                                                const MatchesImporterOptionNames& names = {});

// Writes "name_a name_b" for every pair of `db` with a matches row to `list_path`. Throws
// std::runtime_error if the file cannot be written or an image name holds a space (COLMAP's
// pair lists cannot hold it).
void WriteMatchedPairList(ColmapDatabase& db, const std::vector<ImageRow>& images,
                          const std::string& list_path);

// Writes the pair list beside the database (DATABASE.loflat_pairs.txt), picks the option names
// by the release `colmap help` prints, runs matches_importer with its output in
// DATABASE.loflat_colmap.log and throws std::runtime_error naming that log if it fails.
void VerifyWithColmap(ColmapDatabase& db, const std::vector<ImageRow>& images,
                      const std::string& colmap, int threads,
                      const VerificationOptions& verification, std::ostream& log);

}  // namespace loflat
