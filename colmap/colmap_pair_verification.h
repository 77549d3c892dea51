// --verify colmap: the database's matched pairs verified by `colmap matches_importer --match_type
// pairs`, which skips pairs that already have a two-view geometry (so a rerun resumes too).
#pragma once

#include <iosfwd>
#include <string>
#include <vector>

#include "colmap/colmap_database.h"
#include "colmap/geometric_verification.h"

namespace loflat {

// The matches_importer command line on the CPU with the verification settings; `threads` <= 0
// means all cores (COLMAP's -1).
std::vector<std::string> MatchesImporterCommand(const std::string& colmap,
                                                const std::string& database_path,
                                                const std::string& list_path, int threads,
                                                const VerificationOptions& verification);

// Writes "name_a name_b" for every pair of `db` with a matches row to `list_path`. Throws
// std::runtime_error if the file cannot be written or an image name holds a space (COLMAP's
// pair lists cannot hold it).
void WriteMatchedPairList(ColmapDatabase& db, const std::vector<ImageRow>& images,
                          const std::string& list_path);

// Writes the pair list beside the database (DATABASE.loflat_pairs.txt), runs matches_importer
// with its output in DATABASE.loflat_colmap.log and throws std::runtime_error naming that log if
// it fails.
void VerifyWithColmap(ColmapDatabase& db, const std::vector<ImageRow>& images,
                      const std::string& colmap, int threads,
                      const VerificationOptions& verification, std::ostream& log);

}  // namespace loflat
