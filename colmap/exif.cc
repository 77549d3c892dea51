#include "colmap/exif.h"

#include <algorithm>
#include <cstring>
#include <fstream>

namespace loflat {

namespace {

// TIFF tags (TIFF 6.0, EXIF 2.3).
constexpr uint16_t kTagMake = 0x010F;
constexpr uint16_t kTagModel = 0x0110;
constexpr uint16_t kTagExifIfd = 0x8769;
constexpr uint16_t kTagFocalLength = 0x920A;
constexpr uint16_t kTagFocalLength35mm = 0xA405;
constexpr uint16_t kTagFocalPlaneXResolution = 0xA20E;
constexpr uint16_t kTagFocalPlaneResolutionUnit = 0xA210;
constexpr uint16_t kTagPixelXDimension = 0xA002;
constexpr uint16_t kTagPixelYDimension = 0xA003;

// Bounds-checked reads from a TIFF structure in either byte order.
class TiffReader {
 public:
  TiffReader(const uint8_t* data, size_t size) : data_(data), size_(size) {}

  bool Header(uint32_t* ifd0) {
    if (size_ < 8) return false;
    if (data_[0] == 'I' && data_[1] == 'I') {
      little_endian_ = true;
    } else if (data_[0] == 'M' && data_[1] == 'M') {
      little_endian_ = false;
    } else {
      return false;
    }
    uint16_t magic = 0;
    return U16(2, &magic) && magic == 42 && U32(4, ifd0);
  }

  bool U16(size_t offset, uint16_t* value) const {
    if (offset > size_ || size_ - offset < 2) return false;
    const uint8_t* p = data_ + offset;
    *value = little_endian_ ? static_cast<uint16_t>(p[0] | (p[1] << 8))
                            : static_cast<uint16_t>((p[0] << 8) | p[1]);
    return true;
  }

  bool U32(size_t offset, uint32_t* value) const {
    if (offset > size_ || size_ - offset < 4) return false;
    const uint8_t* p = data_ + offset;
    *value =
        little_endian_
            ? (uint32_t{p[0]} | uint32_t{p[1]} << 8 | uint32_t{p[2]} << 16 | uint32_t{p[3]} << 24)
            : (uint32_t{p[0]} << 24 | uint32_t{p[1]} << 16 | uint32_t{p[2]} << 8 | uint32_t{p[3]});
    return true;
  }

  struct Entry {
    uint16_t tag = 0;
    uint16_t type = 0;
    uint32_t count = 0;
    size_t value_offset = 0;  // where the value bytes are (inline or pointed to)
  };

  // Calls visit(entry) for each entry of the IFD at `offset`.
  template <typename Visit>
  void ForEachEntry(uint32_t offset, Visit&& visit) const {
    uint16_t num_entries = 0;
    if (!U16(offset, &num_entries)) return;
    for (uint32_t i = 0; i < num_entries; ++i) {
      const size_t at = size_t{offset} + 2 + 12 * size_t{i};
      Entry entry;
      uint32_t pointer = 0;
      if (!U16(at, &entry.tag) || !U16(at + 2, &entry.type) || !U32(at + 4, &entry.count) ||
          !U32(at + 8, &pointer)) {
        return;
      }
      const size_t unit = TypeSize(entry.type);
      if (unit == 0) continue;
      const uint64_t num_bytes = uint64_t{unit} * entry.count;
      entry.value_offset = num_bytes <= 4 ? at + 8 : pointer;
      if (entry.value_offset > size_ || size_ - entry.value_offset < num_bytes) continue;
      visit(entry);
    }
  }

  // The first value of a numeric entry (BYTE, SHORT, LONG, SLONG, RATIONAL, SRATIONAL).
  std::optional<double> Number(const Entry& e) const {
    if (e.count == 0) return std::nullopt;
    uint16_t u16 = 0;
    uint32_t a = 0, b = 0;
    switch (e.type) {
      case 1:  // BYTE
        return data_[e.value_offset];
      case 3:  // SHORT
        if (U16(e.value_offset, &u16)) return u16;
        break;
      case 4:  // LONG
        if (U32(e.value_offset, &a)) return a;
        break;
      case 9:  // SLONG
        if (U32(e.value_offset, &a)) return static_cast<int32_t>(a);
        break;
      case 5:  // RATIONAL
        if (U32(e.value_offset, &a) && U32(e.value_offset + 4, &b) && b != 0) {
          return static_cast<double>(a) / b;
        }
        break;
      case 10:  // SRATIONAL
        if (U32(e.value_offset, &a) && U32(e.value_offset + 4, &b) && b != 0) {
          return static_cast<double>(static_cast<int32_t>(a)) / static_cast<int32_t>(b);
        }
        break;
      default:
        break;
    }
    return std::nullopt;
  }

  std::string Ascii(const Entry& e) const {
    if (e.type != 2) return "";
    std::string text(reinterpret_cast<const char*>(data_ + e.value_offset), e.count);
    text = text.substr(0, text.find('\0'));
    while (!text.empty() && (text.back() == ' ' || text.back() == '\t')) text.pop_back();
    return text;
  }

 private:
  static size_t TypeSize(uint16_t type) {
    switch (type) {
      case 1:
      case 2:
      case 6:
      case 7:
        return 1;  // BYTE ASCII SBYTE UNDEFINED
      case 3:
      case 8:
        return 2;  // SHORT SSHORT
      case 4:
      case 9:
      case 11:
        return 4;  // LONG SLONG FLOAT
      case 5:
      case 10:
      case 12:
        return 8;  // RATIONAL SRATIONAL DOUBLE
      default:
        return 0;
    }
  }

  const uint8_t* data_;
  size_t size_;
  bool little_endian_ = true;
};

std::vector<uint8_t> ReadBytes(std::ifstream& file, size_t num_bytes) {
  std::vector<uint8_t> bytes(num_bytes);
  file.read(reinterpret_cast<char*>(bytes.data()), static_cast<std::streamsize>(num_bytes));
  bytes.resize(static_cast<size_t>(std::max<std::streamsize>(file.gcount(), 0)));
  return bytes;
}

// The payload of the first APP1 "Exif\0\0" segment of a JPEG, after that header; empty if none.
std::vector<uint8_t> JpegExifPayload(std::ifstream& file) {
  constexpr int kMaxSegments = 4096;
  for (int segment = 0; segment < kMaxSegments; ++segment) {
    int byte = file.get();
    if (byte != 0xFF) return {};
    while (byte == 0xFF) byte = file.get();  // fill bytes
    if (byte == EOF) return {};
    const int marker = byte;
    if (marker == 0x01 || (marker >= 0xD0 && marker <= 0xD8)) continue;  // no length
    if (marker == 0xD9 || marker == 0xDA) return {};  // EOI, or SOS: no metadata after it
    const int hi = file.get();
    const int lo = file.get();
    if (hi == EOF || lo == EOF) return {};
    const int length = (hi << 8) | lo;
    if (length < 2) return {};
    if (marker == 0xE1) {
      std::vector<uint8_t> payload = ReadBytes(file, length - 2);
      static const uint8_t kExif[6] = {'E', 'x', 'i', 'f', 0, 0};
      if (payload.size() >= 6 && std::memcmp(payload.data(), kExif, 6) == 0) {
        payload.erase(payload.begin(), payload.begin() + 6);
        return payload;
      }
      if (payload.size() != static_cast<size_t>(length - 2)) return {};
    } else {
      file.seekg(length - 2, std::ios::cur);
      if (!file) return {};
    }
  }
  return {};
}

}  // namespace

ExifFocal ParseExifTiff(const uint8_t* data, size_t size) {
  ExifFocal exif;
  TiffReader tiff(data, size);
  uint32_t ifd0 = 0;
  if (data == nullptr || !tiff.Header(&ifd0)) return exif;
  std::optional<uint32_t> exif_ifd;
  tiff.ForEachEntry(ifd0, [&](const TiffReader::Entry& e) {
    if (e.tag == kTagMake) exif.make = tiff.Ascii(e);
    if (e.tag == kTagModel) exif.model = tiff.Ascii(e);
    if (e.tag == kTagExifIfd) {
      if (const auto offset = tiff.Number(e)) exif_ifd = static_cast<uint32_t>(*offset);
    }
  });
  if (!exif_ifd || *exif_ifd == ifd0) return exif;
  tiff.ForEachEntry(*exif_ifd, [&](const TiffReader::Entry& e) {
    const std::optional<double> value = tiff.Number(e);
    if (!value) return;
    switch (e.tag) {
      case kTagFocalLength:
        exif.focal_mm = *value;
        break;
      case kTagFocalLength35mm:
        exif.focal_35mm = *value;
        break;
      case kTagFocalPlaneXResolution:
        exif.focal_plane_x_resolution = *value;
        break;
      case kTagFocalPlaneResolutionUnit:
        exif.focal_plane_unit = static_cast<int>(*value);
        break;
      case kTagPixelXDimension:
        exif.pixel_x_dimension = static_cast<int64_t>(*value);
        break;
      case kTagPixelYDimension:
        exif.pixel_y_dimension = static_cast<int64_t>(*value);
        break;
      default:
        break;
    }
  });
  return exif;
}

ExifFocal ReadExifFocal(const std::string& path) {
  try {
    std::ifstream file(path, std::ios::binary);
    if (!file) return {};
    const std::vector<uint8_t> head = ReadBytes(file, 4);
    if (head.size() < 4) return {};
    if (head[0] == 0xFF && head[1] == 0xD8) {
      file.clear();
      file.seekg(2);
      const std::vector<uint8_t> payload = JpegExifPayload(file);
      return ParseExifTiff(payload.data(), payload.size());
    }
    const bool tiff = (head[0] == 'I' && head[1] == 'I' && head[2] == 42 && head[3] == 0) ||
                      (head[0] == 'M' && head[1] == 'M' && head[2] == 0 && head[3] == 42);
    if (tiff) {
      // IFDs may lie anywhere in a TIFF; read at most 64 MiB of it.
      constexpr size_t kMaxTiffBytes = size_t{64} << 20;
      file.clear();
      file.seekg(0);
      const std::vector<uint8_t> bytes = ReadBytes(file, kMaxTiffBytes);
      return ParseExifTiff(bytes.data(), bytes.size());
    }
  } catch (...) {
    // Odd files give no EXIF, never an error: the focal prior then falls back to the default.
  }
  return {};
}

std::optional<double> FocalPixelsFromExif(const ExifFocal& exif, int64_t width, int64_t height) {
  const double max_size = static_cast<double>(std::max(width, height));
  if (max_size <= 0) return std::nullopt;
  // COLMAP 3.8 divides by 35 (Bitmap::ExifFocalLength), which we keep so that priors agree.
  constexpr double kColmap35mmFilmWidth = 35.0;
  if (exif.focal_35mm && *exif.focal_35mm > 0) {
    return *exif.focal_35mm / kColmap35mmFilmWidth * max_size;
  }
  if (exif.focal_mm && *exif.focal_mm > 0 && exif.focal_plane_x_resolution &&
      *exif.focal_plane_x_resolution > 0) {
    // FocalPlaneResolutionUnit: 2 inch (also the EXIF default when the tag is absent), 3 cm.
    double mm_per_unit = 0;
    if (exif.focal_plane_unit == 2 || exif.focal_plane_unit == 0) mm_per_unit = 25.4;
    if (exif.focal_plane_unit == 3) mm_per_unit = 10.0;
    if (mm_per_unit == 0) return std::nullopt;
    const double pixels_per_mm = *exif.focal_plane_x_resolution / mm_per_unit;
    double focal = *exif.focal_mm * pixels_per_mm;  // in pixels of the original sensor image
    if (exif.pixel_x_dimension && *exif.pixel_x_dimension > 0) {
      focal *= max_size / static_cast<double>(*exif.pixel_x_dimension);
    }
    return focal;
  }
  return std::nullopt;
}

}  // namespace loflat
