// The steps of loflat_reconstruct: COLMAP 3.8 command lines for the SIFT pipeline and for the
// mapper on dense (LoFLAT) matches, the matcher tool's command line, finding sibling tools, and
// running the steps with timing, progress lines and a log (COLMAP_INTEGRATION.md 3.1-3.4).
// Nothing here links LibTorch: the LoFLAT matcher runs as its own process.
#pragma once

#include <iosfwd>
#include <string>
#include <vector>

#include "reconstruction/scene_cameras.h"
#include "reconstruction/track_refinement.h"

namespace loflat {

// Settings shared by every COLMAP call.
struct ColmapSettings {
  std::string colmap = "colmap";               // executable, looked up on PATH if it has no '/'
  int threads = -1;                            // -1: all cores, as COLMAP's default
  std::string camera_model = "SIMPLE_RADIAL";  // ImageReader.camera_model of new images
  bool single_camera = false;                  // ImageReader.single_camera
};

// Which matches the mapper reconstructs from: SIFT (COLMAP's defaults, as a user runs it) or
// dense detector-free matches, whose tracks are short and fragmented.
enum class MatchKind { kSift, kDense };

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

// Options added to `colmap mapper` for dense matches: keep two-view tracks (dense tracks are
// short; dropping them discards ~40% of the points, section 8) and the longer bundle
// adjustment schedule other dense-matcher front ends use (section 3.2).
std::vector<std::string> DenseMapperOptions();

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

// The LoFLAT side's matcher options, passed through to loflat_colmap_match.
struct LoflatMatchSettings {
  std::string tool = "loflat_colmap_match";
  std::string pairs;    // empty: the tool's default
  std::string weights;  // empty: the shipped default (or random weights, with a warning)
  std::string config;
  int resize = 0;              // 0: the tool's default
  bool refine_matches = true;  // false: --no_refine (the fine stage's positions)
};

std::vector<std::string> LoflatMatchCommand(const LoflatMatchSettings& matcher,
                                            const ColmapSettings& settings,
                                            const std::string& database_path,
                                            const std::string& image_path);

// A sibling tool of the running executable: `<dir of self_exe>/../<subdir>/<name>` (the build
// tree: reconstruction/ beside plugin/ and matcher/), then `<dir of self_exe>/<name>` (an install
// prefix's bin/), then `name` itself if it is on PATH. Empty if none exists.
std::string FindSiblingTool(const std::string& name, const std::string& subdir,
                            const std::string& self_exe);

// The running executable (/proc/self/exe), or "" if it cannot be read.
std::string SelfExecutable();

// --gt SPEC: "strecha:GT_DIR", "middlebury:PAR_FILE" or "colmap:MODEL_DIR".
struct GroundTruthSpec {
  std::string kind;  // "strecha", "middlebury" or "colmap"
  std::string path;
};

// Throws std::invalid_argument (a usage error) for another kind or an empty path.
GroundTruthSpec ParseGroundTruthSpec(const std::string& spec);

// The ground-truth cameras; Strecha image paths are `image_path/<name>`. Throws
// std::runtime_error naming the file or folder at fault.
std::vector<SceneCamera> LoadGroundTruth(const GroundTruthSpec& spec,
                                         const std::string& image_path);

// The cameras whose image `image_path`/<name> exists: ground truth of photos that were not given
// to the reconstruction is not part of the experiment (templeRing's file lists 47 cameras, the
// shared folder holds 19 of its images; counting the others as unregistered capped every AUC at
// 171 / 1081 pairs). Throws std::runtime_error naming the folder if none is left.
std::vector<SceneCamera> CamerasWithImages(const std::vector<SceneCamera>& cameras,
                                           const std::string& image_path);

struct StageTime {
  std::string name;  // "feature_extractor", "matching", "mapper", ...
  double seconds = 0.0;
  int exit_code = 0;
};

// Runs one step: prints "[label] name ..." and, while it runs, a line with the elapsed time
// (and the last line of the log) at most every `heartbeat_s` seconds, then "[label] name done in
// 0:42" or "failed (exit N)". The program's output goes to `log_path`. Throws
// std::runtime_error if the program cannot be started.
StageTime RunStep(const std::string& label, const std::string& name,
                  const std::vector<std::string>& argv, const std::string& log_path,
                  std::ostream& progress, double heartbeat_s = 15.0);

// What one matcher's pipeline left in its workspace.
struct PipelineRun {
  std::string matcher;    // "loflat" or "sift"
  std::string workspace;  // W/<matcher>
  std::string database_path, sparse_dir, log_path;
  std::vector<StageTime> stages;
  int database_images = 0;  // images the database lists after matching
  int verified_pairs = 0;   // two_view_geometries rows with inliers: what the mapper can use
  std::vector<std::string> model_dirs;  // sparse/0, sparse/1, ... after the mapper
  // A step before the mapper that failed (the run stops there); empty if none.
  std::string failed_step;
  int mapper_exit_code = 0;  // nonzero e.g. when COLMAP finds no initial pair
};

struct PipelineSettings {
  ColmapSettings colmap;
  LoflatMatchSettings loflat;
  std::string sift_pairs = "auto";
  double heartbeat_s = 15.0;
};

// Runs `matcher` ("loflat": loflat_colmap_match then the dense mapper; "sift": feature
// extraction, SIFT matching and the default mapper) on `image_path`, in `workspace`
// (database.db, sparse/N, colmap.log; a previous sparse/ is replaced, the database is reused
// so that interrupted matching resumes). Failed programs are recorded, not thrown; throws
// std::runtime_error for folders that cannot be created and programs that cannot be started,
// std::invalid_argument for an unknown matcher.
PipelineRun RunMatcherPipeline(const std::string& matcher, const PipelineSettings& settings,
                               const std::string& image_path, const std::string& workspace,
                               std::ostream& progress);

// --refine: photometric track refinement, re-triangulation and bundle adjustment of one model.
struct RefineSettings {
  TrackRefinementOptions tracks;
  bool clear_points = false;  // point_triangulator --clear_points (default: keep the tracks)
  // > 0: tracks.search_radius is replaced by AutoRefineRadius(model, auto_radius_resize).
  int auto_radius_resize = 0;
};

// The search radius for matches made at `matching_resize` (longer side) on larger photos:
// keypoints are merged in cells of 2 matching pixels, so their offsets grow with the downscale
// s = (largest camera side) / matching_resize: max(2, round(1.5 s)), at most 16. Measured on
// Herz-Jesus-P8 (3072 px photos, 840 px matching, s = 3.7): radius 2 left 11122 of 19316
// observations at the search edge (AUC@1 31.2 -> 49.5 %), radius 5 4072 (-> 61.9 %).
int AutoRefineRadius(const ColmapModel& model, int matching_resize);

struct RefinementRun {
  std::string model_dir;          // the refined model, in the mapper's folder (W/sparse/N)
  std::string unrefined_dir;      // the mapper's model, moved to W/sparse/N_unrefined
  std::vector<StageTime> stages;  // track_refinement, point_triangulator, bundle_adjuster
  TrackRefinementStats tracks;
  int keypoint_rows_rewritten = 0;  // database keypoints rows (images) rewritten
  bool clear_points = false;
  // The step that failed ("track_refinement: <why>", "point_triangulator", ...); empty on
  // success. After a failure model_dir still holds the mapper's model and the database its
  // original keypoints.
  std::string failed_step;
};

// Refines the mapper's model `model_dir` of `run` (images read from `image_path`): moves the
// observations (RefineTracks), writes them into the database's keypoints rows (same indices) and
// a copy of the model, runs `point_triangulator` and `bundle_adjuster` in W/refine/, then moves
// `model_dir` to `model_dir`_unrefined and the result to `model_dir`. Other models of sparse/
// are left as they are (the database rows of their images may have moved). Failures are
// recorded, not thrown, except for folders that cannot be written.
RefinementRun RefineModel(const PipelineSettings& settings, const RefineSettings& refine,
                          const PipelineRun& run, const std::string& model_dir,
                          const std::string& image_path, std::ostream& progress);

// Images in a COLMAP database (its `images` table); 0 if the file does not exist. Opens it
// read-only; throws std::runtime_error if it is not a database with an images table.
int CountDatabaseImages(const std::string& database_path);

// Image pairs with a verified two-view geometry (rows > 0); 0 if there is no such table.
int CountVerifiedPairs(const std::string& database_path);

}  // namespace loflat
