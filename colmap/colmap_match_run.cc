#include "colmap/colmap_match_run.h"

#include <filesystem>
#include <ostream>
#include <stdexcept>
#include <vector>

#include "colmap/database_claim.h"
#include "colmap/database_schema_release.h"
#include "colmap/match_preflight.h"
#include "colmap/pair_selection.h"

namespace loflat {

namespace {

constexpr char kPrefix[] = "loflat_colmap_match: ";

void CheckImageFolder(const std::string& image_path) {
  if (!std::filesystem::exists(image_path)) {
    throw std::runtime_error("image folder '" + image_path + "' does not exist");
  }
  if (!std::filesystem::is_directory(image_path)) {
    throw std::runtime_error("image folder '" + image_path + "' is not a directory");
  }
}

ImageScan ScanFolder(const std::string& image_path, std::ostream& log) {
  ImageScan scan = ScanImages(image_path);
  if (scan.skipped_directory_links > 0) {
    log << kPrefix << "skipped " << scan.skipped_directory_links
        << " symbolic link(s) to folders under '" << image_path << "' (not followed, as COLMAP)\n";
  }
  return scan;
}

// Registration of the scanned images beside those the claimed database lists.
RegistrationPlan PlanFolderRegistration(const ColmapMatchRequest& request, const ImageScan& scan,
                                        DatabaseClaim& claim, std::ostream& log) {
  std::vector<ImageRow> listed;
  std::vector<camera_t> camera_ids;
  if (claim.has_database()) {
    listed = claim.database().ReadImages();
    for (const CameraRow& camera : claim.database().ReadCameras()) {
      camera_ids.push_back(camera.camera_id);
    }
  }
  RegistrationPlan plan =
      PlanRegistration(listed, camera_ids, request.image_path, scan.names, request.cameras,
                       request.matching.overwrite, request.database_path);
  for (const std::string& note : plan.notes) log << kPrefix << note << "\n";
  return plan;
}

// The images to match: the pair list must name only them, and there must be two.
void CheckImagesToMatch(const ColmapMatchRequest& request, const RegistrationPlan& plan) {
  std::vector<std::string> names;
  for (const auto& entry : plan.sizes) names.push_back(entry.first);
  if (!request.pair_file.empty()) ReadPairList(request.pair_file, names);
  if (names.size() < 2) {
    throw std::runtime_error("image folder '" + request.image_path + "' gives " +
                             std::to_string(names.size()) +
                             " image(s) to match; at least 2 are needed");
  }
}

void LogRegistration(const std::string& database_path, const RegistrationSummary& registered,
                     std::ostream& log) {
  log << kPrefix << database_path << ": " << registered.existing_images
      << " images already listed, " << registered.added_images << " added with "
      << registered.added_cameras << " new camera(s)";
  if (registered.dropped_images > 0) {
    log << ", " << registered.dropped_images
        << " dropped (missing from the folder or without their camera)";
  }
  if (registered.moved_frames > 0) {
    log << ", " << registered.moved_frames << " frame(s) put into their camera's rig";
  }
  log << "\n";
}

std::vector<std::string> ImagePaths(const std::string& image_path,
                                    const std::vector<ImageRow>& images) {
  std::vector<std::string> paths;
  for (const ImageRow& image : images) {
    paths.push_back((std::filesystem::path(image_path) / image.name).string());
  }
  return paths;
}

}  // namespace

ColmapMatchSummary RunColmapMatch(const ColmapMatchRequest& request,
                                  const MatchingBackendFactory& make_matcher, std::ostream& log) {
  CheckImageFolder(request.image_path);
  const ImageScan scan = ScanFolder(request.image_path, log);
  DatabaseClaim claim(request.database_path, request.wait, request.busy_timeout_ms, log);
  const RegistrationPlan plan = PlanFolderRegistration(request, scan, claim, log);
  CheckImagesToMatch(request, plan);
  if (claim.has_database() && !request.matching.overwrite) claim.database().CheckRows();

  const std::unique_ptr<MatchingBackend> matcher = make_matcher();
  CheckModelSizes(plan.sizes, *matcher);
  std::vector<cv::Size> sizes;
  for (const auto& entry : plan.sizes) {
    sizes.emplace_back(static_cast<int>(entry.second.width), static_cast<int>(entry.second.height));
  }
  matcher->DeclareImageSizes(sizes);
  CheckMemoryBudget(plan.sizes, *matcher, request.resize_longer_side, request.cache_bytes,
                    request.memory_budget_bytes, log);
  if (claim.has_database()) {
    CheckExistingData(claim.database(), plan.kept, matcher->source().Fingerprint(),
                      request.matching.overwrite);
  }

  ColmapDatabase& database =
      claim.has_database()
          ? claim.database()
          : claim.Create(ReleaseForNewDatabase(request.colmap_version, "colmap", kPrefix, log));
  LogRegistration(request.database_path, ApplyRegistration(database, plan), log);
  const std::vector<ImageRow> images = database.ReadImages();
  matcher->SetImagePaths(ImagePaths(request.image_path, images));
  if (request.after_registration) {
    return request.after_registration(database, images, plan.sizes, *matcher);
  }
  return MatchIntoDatabase(database, images, matcher->source(), request.matching, log);
}

}  // namespace loflat
