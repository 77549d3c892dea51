// The command lines of the COLMAP steps of loflat_reconstruct: the SIFT pipeline, the mapper
// on dense (LoFLAT) matches, point_triangulator and bundle_adjuster for --refine, and the matcher
// tool's own command line (COLMAP_INTEGRATION.md 3.1-3.3), with the option names of the COLMAP
// release that runs them (3.8 to 3.13).
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "colmap/database_schema_release.h"

namespace loflat {

// Settings shared by every COLMAP call.
struct ColmapSettings {
  std::string colmap = "colmap";               // executable, looked up on PATH if it has no '/'
  int threads = -1;                            // -1: all cores, as COLMAP's default
  std::string camera_model = "SIMPLE_RADIAL";  // ImageReader.camera_model of new images
  bool single_camera = false;                  // ImageReader.single_camera
  // The release of `colmap` (DetectColmapRelease), which picks the option names; nullopt: not
  // known, 3.8's names.
  std::optional<ColmapRelease> release;
};

// The options whose names changed between the releases 3.8 and 3.13 (each release's
// controllers/option_manager.cc): 3.13 renamed SiftExtraction/SiftMatching.{use_gpu,
// num_threads} to FeatureExtraction/FeatureMatching.*, and 3.12 replaced
// BundleAdjustment.refine_extrinsics by refine_rig_from_world (poses of frames; a trivial rig's
// sensor_from_rig is the identity and stays fixed).
struct ColmapOptionNames {
  std::string extraction_use_gpu;
  std::string extraction_num_threads;
  std::string matching_use_gpu;
  std::string matching_num_threads;
  std::string refine_poses;
};
// The names for `release` (nullopt: 3.8's). Releases after 3.13 get 3.13's.
ColmapOptionNames OptionNamesFor(const std::optional<ColmapRelease>& release);

// Which matches the mapper reconstructs from: SIFT (COLMAP's defaults, as a user runs it), dense
// detector-free matches of one order per pair, whose tracks are short and fragmented, or dense
// matches of both orders kept at anchor cells (loflat_colmap_match --bidirectional
// --anchor_stride), whose tracks span all the images that see an anchor.
enum class MatchKind { kSift, kDense, kAnchoredDense };

// `colmap feature_extractor` on the CPU (the Debian build aborts headless without use_gpu 0).
std::vector<std::string> FeatureExtractorCommand(const ColmapSettings& settings,
                                                 const std::string& database_path,
                                                 const std::string& image_path);

// SIFT matching for a pair spec as loflat_colmap_match understands it: "auto" and "exhaustive"
// give `exhaustive_matcher`, "sequential[:K]" `sequential_matcher` with overlap K (default 10),
// "file:PATH" `matches_importer --match_type pairs` on that list (with no matches rows it
// matches SIFT descriptors). Throws std::invalid_argument for other specs (retrieval needs a
// vocabulary tree, which is not shipped).
std::vector<std::string> SiftMatcherCommand(const ColmapSettings& settings,
                                            const std::string& database_path,
                                            const std::string& pairs_spec);

// Options added to `colmap mapper` for dense matches. kDense: keep two-view tracks (dense tracks
// are short; dropping them discards ~40% of the points, section 8) and the longer bundle
// adjustment schedule other dense-matcher front ends use (section 3.2). None for kAnchoredDense,
// whose tracks are as long as SIFT's: COLMAP's own options map them faster and as accurately
// (docs/performance.md), and none for kSift.
std::vector<std::string> DenseMapperOptions(MatchKind kind);

// `colmap mapper` writing output_path/0, 1, ... (output_path must exist).
std::vector<std::string> MapperCommand(const ColmapSettings& settings, MatchKind kind,
                                       const std::string& database_path,
                                       const std::string& image_path,
                                       const std::string& output_path);

// `colmap point_triangulator` (section 3.3): triangulates the database's verified
// correspondences into the model at input_path with its poses and intrinsics fixed (3.8 sets
// fix_existing_images and turns intrinsic refinement off), then a points-only global BA; writes
// output_path (must exist). With `clear_points` the model's points and observations are dropped
// and the points2D re-read from the database; without it the existing tracks (and the model's
// own points2D) are kept, extended and merged. Dense matches get DenseMapperOptions.
std::vector<std::string> PointTriangulatorCommand(const ColmapSettings& settings, MatchKind kind,
                                                  const std::string& database_path,
                                                  const std::string& image_path,
                                                  const std::string& input_path,
                                                  const std::string& output_path,
                                                  bool clear_points);

// `colmap bundle_adjuster`: poses, points, focal length and extra parameters refined, the
// principal point fixed (3.8's defaults, stated so that they do not drift with the binary).
std::vector<std::string> BundleAdjusterCommand(const ColmapSettings& settings,
                                               const std::string& input_path,
                                               const std::string& output_path);

// `colmap image_deleter`: the model of input_path without the images named in names_path (one
// per line), into output_path (must exist).
std::vector<std::string> ImageDeleterCommand(const ColmapSettings& settings,
                                             const std::string& input_path,
                                             const std::string& output_path,
                                             const std::string& names_path);

// The LoFLAT side's matcher options, passed through to loflat_colmap_match.
struct LoflatMatchSettings {
  std::string tool = "loflat_colmap_match";
  std::string pairs;    // empty: the tool's default
  std::string weights;  // empty: the shipped default (or random weights, with a warning)
  std::string config;
  int resize = 0;              // 0: the tool's default
  bool refine_matches = true;  // false: --no_refine (the fine stage's positions)
  bool turn_search = true;     // false: --no_turn_search (inference/turn_search.h)
  bool bidirectional = true;   // false: --no_bidirectional (one order of each pair)
  int anchor_stride = 2;       // --anchor_stride N
};

// The kind of matches `matcher` ("sift" or "loflat") gives the mapper with these settings.
MatchKind MatchKindOf(const std::string& matcher, const LoflatMatchSettings& loflat);

// loflat_colmap_match on the database; with a known COLMAP release, a new database gets its schema
// (--colmap_version; the newest supported for a newer release).
std::vector<std::string> LoflatMatchCommand(const LoflatMatchSettings& matcher,
                                            const ColmapSettings& settings,
                                            const std::string& database_path,
                                            const std::string& image_path);

}  // namespace loflat
