// One loflat_colmap_match run from checked options to a matched database: scan the image folder,
// claim the database, plan the registration, check every input, the matcher's model sizes and
// memory and the existing rows, and only then create or write the database and match into it.
// A refused run writes nothing and creates no database.
#pragma once

#include <cstdint>
#include <functional>
#include <iosfwd>
#include <memory>
#include <string>

#include "colmap/colmap_matching.h"
#include "colmap/image_registration.h"
#include "colmap/match_preflight.h"
#include "colmap/matching_backend.h"

namespace loflat {

// What a run does once the images are registered, instead of matching them (a shard plan): it is
// given the database, its images (the matcher's indices), their sizes and the matcher, whose
// image paths are set.
using AfterRegistration = std::function<ColmapMatchSummary(
    ColmapDatabase&, const std::vector<ImageRow>&, const NamedImageSizes&, MatchingBackend&)>;

struct ColmapMatchRequest {
  std::string database_path;
  std::string image_path;
  CameraOptions cameras;
  ColmapMatchOptions matching;  // matching.overwrite also drops unusable listed images
  std::string pair_file;        // the list of --pairs file:PATH, checked against the images
  int64_t memory_budget_bytes = 0;
  int resize_longer_side = 840;  // the requested matching resolution, for the memory check
  int64_t cache_bytes = 0;       // the feature cache, for the memory check
  int busy_timeout_ms = 60000;
  bool wait = false;  // wait for another run on the database instead of refusing
  // The COLMAP release whose schema a new database gets ("3.8" ... "3.13"; empty: that of the
  // installed `colmap`, see ReleaseForNewDatabase). An existing database keeps its own.
  std::string colmap_version;
  AfterRegistration after_registration;  // empty: match into the database
};

// Makes the matcher once the inputs and the database's rows have been checked.
using MatchingBackendFactory = std::function<std::unique_ptr<MatchingBackend>()>;

// Runs the request, with notes and progress on `log`. Throws std::runtime_error /
// DatabaseError naming the input at fault (image folder, database, image, pair list).
ColmapMatchSummary RunColmapMatch(const ColmapMatchRequest& request,
                                  const MatchingBackendFactory& make_matcher, std::ostream& log);

}  // namespace loflat
