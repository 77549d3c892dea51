#include "colmap/image_registration.h"

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <set>
#include <stdexcept>

#include <opencv2/imgcodecs.hpp>

#include "colmap/camera_models.h"
#include "colmap/exif.h"
#include "common/image_files.h"

namespace loflat {

namespace {

namespace fs = std::filesystem;

// Width and height from a JPEG's SOF segment, without decoding; nullopt if not found.
std::optional<ImageSize> JpegHeaderSize(const std::string& path) {
  const auto length_invalid = [](int hi, int lo) {
    return hi == EOF || lo == EOF || ((hi << 8) | lo) < 2;
  };
  std::ifstream file(path, std::ios::binary);
  if (file.get() != 0xFF || file.get() != 0xD8) return std::nullopt;
  for (int segment = 0; segment < 4096; ++segment) {
    int byte = file.get();
    if (byte != 0xFF) return std::nullopt;
    while (byte == 0xFF) byte = file.get();
    if (byte == EOF || byte == 0xD9 || byte == 0xDA) return std::nullopt;
    if (byte == 0x01 || (byte >= 0xD0 && byte <= 0xD8)) continue;
    const int hi = file.get();
    const int lo = file.get();
    if (!file || length_invalid(hi, lo)) return std::nullopt;
    const int length = (hi << 8) | lo;
    const bool sof = byte >= 0xC0 && byte <= 0xCF && byte != 0xC4 && byte != 0xC8 && byte != 0xCC;
    if (sof) {
      unsigned char header[5];
      if (!file.read(reinterpret_cast<char*>(header), 5)) return std::nullopt;
      ImageSize size;
      size.height = (header[1] << 8) | header[2];
      size.width = (header[3] << 8) | header[4];
      if (size.width <= 0 || size.height <= 0) return std::nullopt;
      return size;
    }
    file.seekg(length - 2, std::ios::cur);
  }
  return std::nullopt;
}

std::string Quoted(const std::string& s) {
  return "'" + s + "'";
}

std::string JoinLimited(const std::vector<std::string>& items, size_t limit) {
  std::string joined;
  for (size_t i = 0; i < items.size() && i < limit; ++i) {
    joined += (i == 0 ? "" : "; ") + items[i];
  }
  if (items.size() > limit) joined += "; and " + std::to_string(items.size() - limit) + " more";
  return joined;
}

}  // namespace

ImageScan ScanImages(const std::string& dir) {
  std::error_code ec;
  if (!fs::exists(dir, ec))
    throw std::runtime_error("image folder " + Quoted(dir) + " does not exist");
  if (!fs::is_directory(dir, ec)) {
    throw std::runtime_error("image folder " + Quoted(dir) + " is not a directory");
  }
  ImageScan scan;
  const fs::path root(dir);
  // Without follow_directory_symlink the iterator never enters a linked folder.
  for (fs::recursive_directory_iterator it(root, ec), end; it != end; it.increment(ec)) {
    if (ec) break;
    const bool link = it->is_symlink(ec);
    if (link && it->is_directory(ec)) {
      ++scan.skipped_directory_links;
      continue;
    }
    if (it->is_regular_file(ec) && IsImageFile(it->path())) {
      scan.names.push_back(it->path().lexically_relative(root).generic_string());
    }
  }
  if (ec) throw std::runtime_error("cannot list image folder " + Quoted(dir) + ": " + ec.message());
  if (scan.names.empty()) {
    throw std::runtime_error("image folder " + Quoted(dir) +
                             " holds no images (jpg jpeg png bmp tif tiff pgm ppm pnm webp)");
  }
  std::sort(scan.names.begin(), scan.names.end());
  return scan;
}

std::vector<std::string> FindImages(const std::string& dir) {
  return ScanImages(dir).names;
}

ImageSize ReadImageSize(const std::string& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) throw std::runtime_error("image " + Quoted(path) + " does not exist");
  if (!fs::is_regular_file(path, ec)) {
    throw std::runtime_error("image " + Quoted(path) + " is not a regular file");
  }
  if (fs::file_size(path, ec) == 0) throw std::runtime_error("image " + Quoted(path) + " is empty");
  CheckImageDataComplete(path);
  const int no_rotation = cv::IMREAD_IGNORE_ORIENTATION;
  if (const std::optional<ImageSize> header = JpegHeaderSize(path)) {
    // A 1/8-scale decode reads the whole entropy-coded stream at a fraction of the cost.
    const cv::Mat small = cv::imread(path, cv::IMREAD_REDUCED_GRAYSCALE_8 | no_rotation);
    if (small.empty()) throw std::runtime_error("image " + Quoted(path) + " cannot be decoded");
    if (small.cols == (header->width + 7) / 8 && small.rows == (header->height + 7) / 8) {
      return *header;
    }
  }
  const cv::Mat image = cv::imread(path, cv::IMREAD_GRAYSCALE | no_rotation);
  if (image.empty()) throw std::runtime_error("image " + Quoted(path) + " cannot be decoded");
  return {image.cols, image.rows};
}

namespace {

// The camera model of the options, after checking them.
const CameraModelInfo& CheckCameraOptions(const CameraOptions& options) {
  const CameraModelInfo& model = CameraModelByName(options.model);
  if (!options.params.empty() && options.params.size() != model.num_params()) {
    throw std::invalid_argument("camera parameters: model " + model.name + " takes " +
                                std::to_string(model.num_params()) + " (" + model.ParamsInfo() +
                                "), got " + std::to_string(options.params.size()));
  }
  if (!(options.default_focal_factor > 0)) {
    throw std::invalid_argument("default focal length factor must be positive");
  }
  return model;
}

// Images the database already lists are kept (or dropped with `drop_unusable`), but they must be
// there to be matched and have their camera. Fills plan.kept and plan.dropped, appends the kept
// images' sizes to plan.sizes (unreadable files to `problems`) and returns the kept names.
std::set<std::string> PlanListedImages(const std::vector<ImageRow>& listed,
                                       const std::vector<camera_t>& camera_ids,
                                       const std::string& image_dir, bool drop_unusable,
                                       const std::string& database, RegistrationPlan& plan,
                                       std::vector<std::string>& problems) {
  const fs::path root(image_dir);
  std::error_code ec;
  const std::set<camera_t> cameras_present(camera_ids.begin(), camera_ids.end());
  std::set<std::string> listed_names;
  std::vector<std::string> missing, cameraless;
  for (const ImageRow& image : listed) {
    const bool file_missing = !fs::is_regular_file(root / image.name, ec);
    const bool camera_missing = cameras_present.count(image.camera_id) == 0;
    if (drop_unusable && (file_missing || camera_missing)) {
      plan.dropped.push_back(image);
      continue;
    }
    if (file_missing) missing.push_back(Quoted(image.name));
    if (camera_missing) {
      cameraless.push_back(Quoted(image.name) + " (camera_id " + std::to_string(image.camera_id) +
                           ")");
    }
    listed_names.insert(image.name);
    plan.kept.push_back(image);
  }
  if (!missing.empty()) {
    throw std::runtime_error(std::to_string(missing.size()) + " image(s) listed in " + database +
                             " are missing from " + Quoted(image_dir) + ": " +
                             JoinLimited(missing, 10) +
                             "; nothing was written (--overwrite drops them)");
  }
  if (!cameraless.empty()) {
    throw std::runtime_error(
        "table images of " + database + ": " + std::to_string(cameraless.size()) +
        " image(s) name a camera_id that table cameras lacks: " + JoinLimited(cameraless, 10) +
        "; nothing was written (--overwrite registers them again)");
  }
  for (const ImageRow& image : plan.kept) {
    try {
      plan.sizes.emplace_back(image.name, ReadImageSize((root / image.name).string()));
    } catch (const std::runtime_error& e) {
      problems.push_back(e.what());
    }
  }
  return listed_names;
}

// The camera group of a new image under the options' mode.
std::string CameraGroup(const std::string& name, CameraOptions::Mode mode) {
  switch (mode) {
    case CameraOptions::Mode::kPerImage:
      return name;
    case CameraOptions::Mode::kPerFolder:
      return fs::path(name).parent_path().generic_string();
    case CameraOptions::Mode::kSingle:
      return "";
  }
  return "";
}

// Every new file (not listed, first occurrence) is read before anything is written: fills
// plan.added and appends to plan.sizes; unreadable files go to `problems`.
void PlanNewImages(const std::vector<std::string>& names, const std::set<std::string>& listed_names,
                   const std::string& image_dir, CameraOptions::Mode mode, RegistrationPlan& plan,
                   std::vector<std::string>& problems) {
  const fs::path root(image_dir);
  std::set<std::string> seen;
  for (const std::string& name : names) {
    if (listed_names.count(name) > 0 || !seen.insert(name).second) continue;
    const fs::path relative(name);
    if (name.empty() || relative.is_absolute()) {
      throw std::invalid_argument("image name " + Quoted(name) + " must be relative to " +
                                  Quoted(image_dir));
    }
    RegistrationPlan::NewImage image;
    image.name = name;
    try {
      image.size = ReadImageSize((root / relative).string());
    } catch (const std::runtime_error& e) {
      problems.push_back(e.what());
      continue;
    }
    image.group = CameraGroup(name, mode);
    plan.sizes.emplace_back(name, image.size);
    plan.added.push_back(std::move(image));
  }
}

// A new camera for `image` as COLMAP's ImageReader makes it: the given parameters (with a prior),
// else the EXIF focal (with a prior) or the default factor; an absurd EXIF focal is noted in
// `notes` and replaced by the default.
CameraRow NewCamera(const RegistrationPlan::NewImage& image, const fs::path& root,
                    const CameraModelInfo& model, const CameraOptions& options,
                    std::vector<std::string>& notes) {
  CameraRow camera;
  camera.model_id = model.id;
  camera.width = image.size.width;
  camera.height = image.size.height;
  if (!options.params.empty()) {
    camera.params = options.params;
    camera.prior_focal_length = true;
    return camera;
  }
  const double max_side = static_cast<double>(std::max(image.size.width, image.size.height));
  const ExifFocal exif = ReadExifFocal((root / image.name).string());
  std::optional<double> focal = FocalPixelsFromExif(exif, image.size.width, image.size.height);
  if (focal && !(*focal >= options.min_exif_focal_factor * max_side &&
                 *focal <= options.max_exif_focal_factor * max_side)) {
    char note[256];
    std::snprintf(note, sizeof(note),
                  "image '%s': EXIF focal of %.0f px is %.1f x the image size, outside "
                  "[%g, %g]; using the default %g x max(w, h) without a prior",
                  image.name.c_str(), *focal, *focal / max_side, options.min_exif_focal_factor,
                  options.max_exif_focal_factor, options.default_focal_factor);
    notes.push_back(note);
    focal.reset();
  }
  camera.prior_focal_length = focal.has_value();
  const double f = focal.value_or(options.default_focal_factor * max_side);
  camera.params = InitialCameraParams(model, f, image.size.width, image.size.height);
  return camera;
}

// Cameras: one per group, from its first image (as COLMAP's ImageReader); sizes must agree.
void PlanCameras(const std::string& image_dir, const CameraModelInfo& model,
                 const CameraOptions& options, RegistrationPlan& plan) {
  const fs::path root(image_dir);
  std::map<std::string, size_t> camera_of_group;
  std::map<std::string, std::string> first_of_group;
  for (const RegistrationPlan::NewImage& image : plan.added) {
    auto it = camera_of_group.find(image.group);
    if (it != camera_of_group.end()) {
      const CameraRow& shared = plan.cameras[it->second].second;
      if (shared.width != image.size.width || shared.height != image.size.height) {
        throw std::runtime_error(
            "images " + Quoted(first_of_group[image.group]) + " (" + std::to_string(shared.width) +
            "x" + std::to_string(shared.height) + ") and " + Quoted(image.name) + " (" +
            std::to_string(image.size.width) + "x" + std::to_string(image.size.height) +
            ") cannot share a camera: their sizes differ (use one camera per image)");
      }
      continue;
    }
    const CameraRow camera = NewCamera(image, root, model, options, plan.notes);
    camera_of_group.emplace(image.group, plan.cameras.size());
    plan.cameras.emplace_back(image.group, camera);
    first_of_group.emplace(image.group, image.name);
  }
}

}  // namespace

RegistrationPlan PlanRegistration(const std::vector<ImageRow>& listed,
                                  const std::vector<camera_t>& camera_ids,
                                  const std::string& image_dir,
                                  const std::vector<std::string>& names,
                                  const CameraOptions& options, bool drop_unusable,
                                  const std::string& database_path) {
  const CameraModelInfo& model = CheckCameraOptions(options);
  std::error_code ec;
  if (!fs::is_directory(image_dir, ec)) {
    throw std::runtime_error("image folder " + Quoted(image_dir) +
                             " does not exist or is not a folder");
  }
  const std::string database = database_path.empty() ? "the database" : Quoted(database_path);
  RegistrationPlan plan;
  plan.repair_frames = drop_unusable;
  std::vector<std::string> problems;
  const std::set<std::string> listed_names =
      PlanListedImages(listed, camera_ids, image_dir, drop_unusable, database, plan, problems);
  PlanNewImages(names, listed_names, image_dir, options.mode, plan, problems);
  if (!problems.empty()) {
    throw std::runtime_error("cannot register " + std::to_string(problems.size()) +
                             " image(s), nothing was written: " + JoinLimited(problems, 10));
  }
  PlanCameras(image_dir, model, options, plan);
  return plan;
}

RegistrationSummary ApplyRegistration(ColmapDatabase& database, const RegistrationPlan& plan) {
  RegistrationSummary summary;
  summary.existing_images = static_cast<int>(plan.kept.size());
  const bool repair = plan.repair_frames && database.schema().schema == DatabaseSchema::kColmap312;
  if (plan.dropped.empty() && plan.added.empty() && !repair) return summary;
  ColmapDatabase::Transaction transaction = database.BeginTransaction();
  if (repair) summary.moved_frames = database.RepairFrameRigs();
  for (const ImageRow& image : plan.dropped) {
    database.DeleteKeypoints(image.image_id);
    database.DeleteDescriptors(image.image_id);
    database.DeleteImage(image.image_id);
    ++summary.dropped_images;
  }
  std::map<std::string, CameraRow> cameras(plan.cameras.begin(), plan.cameras.end());
  std::map<std::string, camera_t> camera_ids;
  for (const RegistrationPlan::NewImage& image : plan.added) {
    auto it = camera_ids.find(image.group);
    if (it == camera_ids.end()) {
      it = camera_ids.emplace(image.group, database.AddCamera(cameras.at(image.group))).first;
      ++summary.added_cameras;
    }
    ImageRow row;
    row.name = image.name;
    row.camera_id = it->second;
    database.AddImage(row);
    ++summary.added_images;
  }
  transaction.Commit();
  return summary;
}

RegistrationSummary RegisterImages(ColmapDatabase& database, const std::string& image_dir,
                                   const std::vector<std::string>& names,
                                   const CameraOptions& options) {
  std::vector<camera_t> camera_ids;
  for (const CameraRow& camera : database.ReadCameras()) camera_ids.push_back(camera.camera_id);
  const RegistrationPlan plan = PlanRegistration(database.ReadImages(), camera_ids, image_dir,
                                                 names, options, false, database.path());
  return ApplyRegistration(database, plan);
}

}  // namespace loflat
