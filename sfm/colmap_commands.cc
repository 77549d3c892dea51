#include "sfm/colmap_commands.h"

#include <stdexcept>

namespace loflat {

namespace {

std::string Bool(bool value) {
  return value ? "1" : "0";
}

void AddThreads(std::vector<std::string>& argv, const std::string& option, int threads) {
  argv.push_back(option);
  argv.push_back(std::to_string(threads));
}

bool StartsWith(const std::string& text, const std::string& prefix) {
  return text.rfind(prefix, 0) == 0;
}

}  // namespace

ColmapOptionNames OptionNamesFor(const std::optional<ColmapRelease>& release) {
  const int key = release ? release->MinorKey() : kOldestSupportedRelease.MinorKey();
  const bool feature_names = key >= ColmapRelease{3, 13, -1}.MinorKey();
  const bool rig_poses = key >= ColmapRelease{3, 12, -1}.MinorKey();
  ColmapOptionNames names;
  names.extraction_use_gpu =
      feature_names ? "--FeatureExtraction.use_gpu" : "--SiftExtraction.use_gpu";
  names.extraction_num_threads =
      feature_names ? "--FeatureExtraction.num_threads" : "--SiftExtraction.num_threads";
  names.matching_use_gpu = feature_names ? "--FeatureMatching.use_gpu" : "--SiftMatching.use_gpu";
  names.matching_num_threads =
      feature_names ? "--FeatureMatching.num_threads" : "--SiftMatching.num_threads";
  names.refine_poses = rig_poses ? "--BundleAdjustment.refine_rig_from_world"
                                 : "--BundleAdjustment.refine_extrinsics";
  return names;
}

std::vector<std::string> FeatureExtractorCommand(const ColmapSettings& settings,
                                                 const std::string& database_path,
                                                 const std::string& image_path) {
  std::vector<std::string> argv = {settings.colmap,
                                   "feature_extractor",
                                   "--database_path",
                                   database_path,
                                   "--image_path",
                                   image_path,
                                   "--ImageReader.camera_model",
                                   settings.camera_model,
                                   "--ImageReader.single_camera",
                                   Bool(settings.single_camera),
                                   OptionNamesFor(settings.release).extraction_use_gpu,
                                   "0"};
  AddThreads(argv, OptionNamesFor(settings.release).extraction_num_threads, settings.threads);
  return argv;
}

std::vector<std::string> SiftMatcherCommand(const ColmapSettings& settings,
                                            const std::string& database_path,
                                            const std::string& pairs_spec) {
  std::vector<std::string> argv = {settings.colmap};
  if (pairs_spec.empty() || pairs_spec == "auto" || pairs_spec == "exhaustive") {
    argv.push_back("exhaustive_matcher");
  } else if (pairs_spec == "sequential" || StartsWith(pairs_spec, "sequential:")) {
    std::string overlap = "10";
    if (pairs_spec.size() > 11) {
      overlap = pairs_spec.substr(11);
      size_t used = 0;
      int value = 0;
      try {
        value = std::stoi(overlap, &used);
      } catch (const std::exception&) {
        used = 0;
      }
      if (used != overlap.size() || value < 1) {
        throw std::invalid_argument("--pairs: sequential:K needs a positive K, not '" + pairs_spec +
                                    "'");
      }
    }
    argv.insert(argv.end(), {"sequential_matcher", "--SequentialMatching.overlap", overlap});
  } else if (StartsWith(pairs_spec, "file:") && pairs_spec.size() > 5) {
    argv.insert(argv.end(), {"matches_importer", "--match_list_path", pairs_spec.substr(5),
                             "--match_type", "pairs"});
  } else {
    throw std::invalid_argument("--pairs '" + pairs_spec +
                                "' has no SIFT equivalent (use auto, exhaustive, sequential[:K] "
                                "or file:PATH)");
  }
  const ColmapOptionNames names = OptionNamesFor(settings.release);
  argv.insert(argv.end(), {"--database_path", database_path, names.matching_use_gpu, "0"});
  AddThreads(argv, names.matching_num_threads, settings.threads);
  return argv;
}

std::vector<std::string> DenseMapperOptions(MatchKind kind) {
  switch (kind) {
    case MatchKind::kDense:
      return {"--Mapper.tri_ignore_two_view_tracks",   "0",
              "--Mapper.ba_local_max_num_iterations",  "40",
              "--Mapper.ba_local_max_refinements",     "3",
              "--Mapper.ba_global_max_num_iterations", "100"};
    case MatchKind::kAnchoredDense:
    case MatchKind::kSift:
      break;
  }
  return {};
}

MatchKind MatchKindOf(const std::string& matcher, const LoflatMatchSettings& loflat) {
  if (matcher == "sift") return MatchKind::kSift;
  return loflat.bidirectional ? MatchKind::kAnchoredDense : MatchKind::kDense;
}

std::vector<std::string> MapperCommand(const ColmapSettings& settings, MatchKind kind,
                                       const std::string& database_path,
                                       const std::string& image_path,
                                       const std::string& output_path) {
  std::vector<std::string> argv = {settings.colmap, "mapper",   "--database_path", database_path,
                                   "--image_path",  image_path, "--output_path",   output_path};
  AddThreads(argv, "--Mapper.num_threads", settings.threads);
  // COLMAP discards every model with fewer than min(images, 10) registered images, so a
  // 10-image collection with one image that does not register ends with no model at all
  // (measured on sacre_coeur); the report takes the largest model anyway.
  argv.insert(argv.end(), {"--Mapper.min_model_size", "3"});
  const std::vector<std::string> dense = DenseMapperOptions(kind);
  argv.insert(argv.end(), dense.begin(), dense.end());
  return argv;
}

std::vector<std::string> PointTriangulatorCommand(const ColmapSettings& settings, MatchKind kind,
                                                  const std::string& database_path,
                                                  const std::string& image_path,
                                                  const std::string& input_path,
                                                  const std::string& output_path,
                                                  bool clear_points) {
  std::vector<std::string> argv = {settings.colmap, "point_triangulator", "--database_path",
                                   database_path,   "--image_path",       image_path,
                                   "--input_path",  input_path,           "--output_path",
                                   output_path,     "--clear_points",     Bool(clear_points)};
  AddThreads(argv, "--Mapper.num_threads", settings.threads);
  const std::vector<std::string> dense = DenseMapperOptions(kind);
  argv.insert(argv.end(), dense.begin(), dense.end());
  return argv;
}

std::vector<std::string> BundleAdjusterCommand(const ColmapSettings& settings,
                                               const std::string& input_path,
                                               const std::string& output_path) {
  return {settings.colmap,
          "bundle_adjuster",
          "--input_path",
          input_path,
          "--output_path",
          output_path,
          "--BundleAdjustment.refine_focal_length",
          "1",
          "--BundleAdjustment.refine_principal_point",
          "0",
          "--BundleAdjustment.refine_extra_params",
          "1",
          OptionNamesFor(settings.release).refine_poses,
          "1"};
}

std::vector<std::string> ImageDeleterCommand(const ColmapSettings& settings,
                                             const std::string& input_path,
                                             const std::string& output_path,
                                             const std::string& names_path) {
  return {settings.colmap, "image_deleter", "--input_path",       input_path,
          "--output_path", output_path,     "--image_names_path", names_path};
}

std::vector<std::string> LoflatMatchCommand(const LoflatMatchSettings& matcher,
                                            const ColmapSettings& settings,
                                            const std::string& database_path,
                                            const std::string& image_path) {
  std::vector<std::string> argv = {matcher.tool, database_path,    "--image_path",
                                   image_path,   "--camera_model", settings.camera_model};
  if (settings.single_camera) argv.push_back("--single_camera");
  if (!matcher.pairs.empty()) argv.insert(argv.end(), {"--pairs", matcher.pairs});
  if (!matcher.weights.empty()) argv.insert(argv.end(), {"--weights", matcher.weights});
  if (!matcher.config.empty()) argv.insert(argv.end(), {"--config", matcher.config});
  if (matcher.resize > 0) argv.insert(argv.end(), {"--resize", std::to_string(matcher.resize)});
  if (!matcher.refine_matches) argv.push_back("--no_refine");
  if (!matcher.turn_search) argv.push_back("--no_turn_search");
  if (!matcher.bidirectional) argv.push_back("--no_bidirectional");
  argv.insert(argv.end(), {"--anchor_stride", std::to_string(matcher.anchor_stride)});
  // The matcher's own default (0) is all cores, COLMAP's is -1.
  if (settings.threads > 0) AddThreads(argv, "--threads", settings.threads);
  if (settings.release && settings.release->MinorKey() >= kOldestSupportedRelease.MinorKey()) {
    const bool newer = settings.release->MinorKey() > kNewestSupportedRelease.MinorKey();
    argv.insert(argv.end(), {"--colmap_version",
                             (newer ? kNewestSupportedRelease : *settings.release).ToString()});
  }
  return argv;
}

}  // namespace loflat
