#include "colmap/colmap_pair_verification.h"

#include <fstream>
#include <map>
#include <ostream>
#include <stdexcept>

#include "common/subprocess.h"

namespace loflat {

MatchesImporterOptionNames OptionNamesOfRelease(const std::optional<ColmapRelease>& release) {
  MatchesImporterOptionNames names;
  if (!release) return names;
  if (release->MinorKey() >= ColmapRelease{3, 9}.MinorKey()) names.verification = "TwoViewGeometry";
  if (release->MinorKey() >= ColmapRelease{3, 13}.MinorKey()) names.matching = "FeatureMatching";
  return names;
}

std::vector<std::string> MatchesImporterCommand(const std::string& colmap,
                                                const std::string& database_path,
                                                const std::string& list_path, int threads,
                                                const VerificationOptions& v,
                                                const MatchesImporterOptionNames& names) {
  const std::string m = "--" + names.matching + ".", g = "--" + names.verification + ".";
  return {colmap,
          "matches_importer",
          "--database_path",
          database_path,
          "--match_list_path",
          list_path,
          "--match_type",
          "pairs",
          m + "use_gpu",
          "0",
          m + "num_threads",
          std::to_string(threads > 0 ? threads : -1),
          g + "max_error",
          std::to_string(v.max_error_px),
          g + "confidence",
          std::to_string(v.confidence),
          g + "max_num_trials",
          std::to_string(v.max_iterations),
          g + "min_inlier_ratio",
          std::to_string(v.min_inlier_ratio),
          g + "min_num_inliers",
          std::to_string(v.min_num_inliers)};
}

void WriteMatchedPairList(ColmapDatabase& db, const std::vector<ImageRow>& images,
                          const std::string& list_path) {
  std::map<image_t, std::string> names;
  for (const ImageRow& image : images) names[image.image_id] = image.name;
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

void VerifyWithColmap(ColmapDatabase& db, const std::vector<ImageRow>& images,
                      const std::string& colmap, int threads,
                      const VerificationOptions& verification, std::ostream& log) {
  const std::string list_path = db.path() + ".loflat_pairs.txt";
  WriteMatchedPairList(db, images, list_path);
  std::string why;
  const std::optional<ColmapRelease> release = QueryColmapRelease(colmap, &why);
  if (!release) log << "verification: " << why << "; using COLMAP 3.8's option names\n";
  const std::vector<std::string> command = MatchesImporterCommand(
      colmap, db.path(), list_path, threads, verification, OptionNamesOfRelease(release));
  log << "verification: " << CommandString(command) << "\n";
  const ProcessResult result = RunProcess(command, db.path() + ".loflat_colmap.log");
  if (result.exit_code != 0) {
    throw std::runtime_error("colmap matches_importer failed (exit " +
                             std::to_string(result.exit_code) + "); its output is in '" +
                             db.path() + ".loflat_colmap.log'");
  }
}

}  // namespace loflat
