// Registering the images of a folder in a COLMAP database with cameras as COLMAP's
// feature_extractor makes them (ImageReader in src/base/image_reader.cc@3.8): model SIMPLE_RADIAL
// by default, focal length from EXIF with prior_focal_length = 1, else
// default_focal_factor * max(w, h) with prior 0, principal point at the centre, extra params 0.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "plugin/colmap_database.h"

namespace loflat {

// Image files under `dir` (recursively, following symbolic links), by extension, case-insensitive:
// jpg jpeg png bmp tif tiff pgm ppm pnm webp. Names are relative to `dir`, '/'-separated, sorted.
// Throws std::runtime_error naming `dir` if it is not a folder or holds no image.
std::vector<std::string> FindImages(const std::string& dir);

struct ImageSize {
  int64_t width = 0;
  int64_t height = 0;
};

// The size of an image as COLMAP sees it: the stored pixel grid, without applying the EXIF
// orientation (COLMAP reads images with FreeImage, which does not rotate them). Keypoints must be
// computed on images loaded the same way (cv::IMREAD_IGNORE_ORIENTATION). Throws
// std::runtime_error naming the file if it is missing, empty or cannot be decoded.
ImageSize ReadImageSize(const std::string& path);

struct CameraOptions {
  std::string model = "SIMPLE_RADIAL";
  // kPerImage: one camera per image; kPerFolder: one per sub-folder of the image folder;
  // kSingle: one for all images. Shared cameras need images of one size.
  enum class Mode { kPerImage, kPerFolder, kSingle } mode = Mode::kPerImage;
  // Optional known parameters in the model's order (then prior_focal_length = 1, as COLMAP).
  std::vector<double> params;
  double default_focal_factor = 1.2;
};

struct RegistrationSummary {
  int existing_images = 0;  // images the database listed before (kept as they were)
  int added_images = 0;
  int added_cameras = 0;
};

// Adds the `names` (relative to `image_dir`) that the database does not list yet, with cameras
// made as COLMAP does; images already listed (same name) are kept as they are. Every file is
// checked first (new images: exists, not empty, decodable; listed images: present in
// `image_dir`), then everything is written in one transaction, so a failure writes nothing.
// Throws std::invalid_argument for bad options (unknown model: the message lists the valid
// ones), std::runtime_error naming the files at fault, DatabaseError for database errors.
RegistrationSummary RegisterImages(ColmapDatabase& database, const std::string& image_dir,
                                   const std::vector<std::string>& names,
                                   const CameraOptions& options);

}  // namespace loflat
