// Registering the images of a folder in a COLMAP database with cameras as COLMAP's
// feature_extractor makes them (ImageReader in src/base/image_reader.cc@3.8): model SIMPLE_RADIAL
// by default, focal length from EXIF with prior_focal_length = 1, else
// default_focal_factor * max(w, h) with prior 0, principal point at the centre, extra params 0.
#pragma once

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "colmap/colmap_database.h"

namespace loflat {

struct ImageScan {
  std::vector<std::string> names;   // relative to the folder, '/'-separated, sorted
  int skipped_directory_links = 0;  // symbolic links to folders, not entered
};

// Image files under `dir`, recursively, by extension, case-insensitive: jpg jpeg png bmp tif tiff
// pgm ppm pnm webp. Like COLMAP, symbolic links to folders are not followed (so link loops cannot
// hang the scan or repeat images) but counted; symbolic links to image files are listed under
// the link's name. Throws std::runtime_error naming `dir` if it does not exist, is not a folder
// or holds no image.
ImageScan ScanImages(const std::string& dir);

// ScanImages(dir).names.
std::vector<std::string> FindImages(const std::string& dir);

struct ImageSize {
  int64_t width = 0;
  int64_t height = 0;
};

// The size of an image as COLMAP sees it: the stored pixel grid, without applying the EXIF
// orientation (COLMAP reads images with FreeImage, which does not rotate them). Keypoints must be
// computed on images loaded the same way (cv::IMREAD_IGNORE_ORIENTATION). Throws
// std::runtime_error naming the file if it is missing, empty, truncated (CheckImageDataComplete)
// or cannot be decoded.
ImageSize ReadImageSize(const std::string& path);

struct CameraOptions {
  std::string model = "SIMPLE_RADIAL";
  // kPerImage: one camera per image; kPerFolder: one per sub-folder of the image folder;
  // kSingle: one for all images. Shared cameras need images of one size.
  enum class Mode { kPerImage, kPerFolder, kSingle } mode = Mode::kPerImage;
  // Optional known parameters in the model's order (then prior_focal_length = 1, as COLMAP).
  std::vector<double> params;
  double default_focal_factor = 1.2;
  // An EXIF focal outside [min, max] x max(w, h) is taken for garbage (e.g. a 35 mm equivalent of
  // 65535) and replaced by the default, with a note.
  double min_exif_focal_factor = 0.05;
  double max_exif_focal_factor = 20.0;
};

struct RegistrationSummary {
  int existing_images = 0;  // images the database listed before (kept as they were)
  int added_images = 0;
  int added_cameras = 0;
  int dropped_images = 0;  // listed images removed (drop_unusable)
  int moved_frames = 0;    // 3.12+ frames put into their cameras' rig (repair_frames)
};

// What registering will do, worked out without writing: every file is checked first.
struct RegistrationPlan {
  struct NewImage {
    std::string name;
    ImageSize size;
    std::string group;  // images of one group share a camera
  };
  std::vector<ImageRow> kept;     // listed images that stay as they are
  std::vector<ImageRow> dropped;  // listed images to remove (missing file or camera)
  std::vector<NewImage> added;
  std::vector<std::pair<std::string, CameraRow>> cameras;  // one per group, in order
  // Every image that will be listed afterwards (kept and added), with its size.
  std::vector<std::pair<std::string, ImageSize>> sizes;
  std::vector<std::string> notes;  // for the log (e.g. an absurd EXIF focal replaced)
  // Put frames whose rig lacks their camera into their camera's rig (drop_unusable).
  bool repair_frames = false;
};

// Plans the registration of `names` (relative to `image_dir`) next to the `listed` images and
// the `camera_ids` the database holds. Listed images must be present in `image_dir` and have
// their camera; with `drop_unusable` those that do not are dropped instead (and re-added if
// `names` holds them). Every file, listed or new, is read (exists, not empty, complete,
// decodable) before anything is decided. Throws as RegisterImages, naming the files at fault.
RegistrationPlan PlanRegistration(const std::vector<ImageRow>& listed,
                                  const std::vector<camera_t>& camera_ids,
                                  const std::string& image_dir,
                                  const std::vector<std::string>& names,
                                  const CameraOptions& options, bool drop_unusable = false,
                                  const std::string& database_path = "");

// Writes a plan in one transaction: dropped images go with their keypoints and descriptors, and
// with repair_frames misplaced frames are moved (ColmapDatabase::RepairFrameRigs).
RegistrationSummary ApplyRegistration(ColmapDatabase& database, const RegistrationPlan& plan);

// Adds the `names` (relative to `image_dir`) that the database does not list yet, with cameras
// made as COLMAP does; images already listed (same name) are kept as they are. Every file is
// checked first (new images: exists, not empty, decodable; listed images: present in
// `image_dir`), then everything is written in one transaction, so a failure writes nothing.
// Throws std::invalid_argument for bad options (unknown model: the message lists the valid
// ones), std::runtime_error naming the files at fault, DatabaseError for database errors.
// Same as PlanRegistration on the database's rows followed by ApplyRegistration.
RegistrationSummary RegisterImages(ColmapDatabase& database, const std::string& image_dir,
                                   const std::vector<std::string>& names,
                                   const CameraOptions& options);

}  // namespace loflat
