// A small EXIF reader, just enough for COLMAP's focal-length prior: the TIFF IFD0 (Make, Model)
// and the Exif IFD (FocalLength, FocalLengthIn35mmFilm, FocalPlaneXResolution,
// FocalPlaneResolutionUnit, PixelX/YDimension) of JPEG files (APP1 "Exif" segment) and of TIFF
// files, in both byte orders. Written from the EXIF 2.3 / TIFF 6.0 specifications.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace loflat {

struct ExifFocal {
  std::optional<double> focal_35mm;                // FocalLengthIn35mmFilm (0xA405), mm
  std::optional<double> focal_mm;                  // FocalLength (0x920A), mm
  std::optional<double> focal_plane_x_resolution;  // FocalPlaneXResolution (0xA20E), px per unit
  int focal_plane_unit = 0;  // FocalPlaneResolutionUnit (0xA210): 2 inch, 3 cm; 0 if absent
  std::optional<int64_t> pixel_x_dimension;  // PixelXDimension (0xA002)
  std::optional<int64_t> pixel_y_dimension;  // PixelYDimension (0xA003)
  std::string make, model;                   // IFD0 Make (0x010F), Model (0x0110)

  bool empty() const {
    return !focal_35mm && !focal_mm && !focal_plane_x_resolution && focal_plane_unit == 0 &&
           !pixel_x_dimension && !pixel_y_dimension && make.empty() && model.empty();
  }
};

// Parses a TIFF structure ("II*\0" or "MM\0*" header) as found after "Exif\0\0" in APP1.
// Never throws: malformed or truncated data gives whatever was read before the fault.
ExifFocal ParseExifTiff(const uint8_t* data, size_t size);

// Reads the EXIF of a JPEG or TIFF file. Never throws: a missing, unreadable or odd file, or one
// without EXIF, gives an empty ExifFocal.
ExifFocal ReadExifFocal(const std::string& path);

// The focal length in pixels of an image of width x height, as COLMAP 3.8 derives it
// (Bitmap::ExifFocalLength): FocalLengthIn35mmFilm / 35 * max(w, h) (COLMAP divides by 35, not by
// the 36 mm film width); else FocalLength[mm] times the focal-plane resolution, in pixels per mm
// of the original sensor image, rescaled by max(w, h) / PixelXDimension when PixelXDimension is
// known (COLMAP's formula; the image may have been resized with its EXIF kept). COLMAP's sensor
// width database (make/model lookup) is not reproduced. nullopt when nothing usable is present.
std::optional<double> FocalPixelsFromExif(const ExifFocal& exif, int64_t width, int64_t height);

}  // namespace loflat
