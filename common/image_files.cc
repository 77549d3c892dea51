#include "common/image_files.h"

#include <algorithm>
#include <cctype>
#include <cstring>
#include <fstream>
#include <iterator>
#include <stdexcept>
#include <vector>

namespace loflat {

namespace {

// Big-endian 16-bit value at `p`.
int BigEndian16(const uint8_t* p) {
  return (p[0] << 8) | p[1];
}

// Big-endian 32-bit value at `p`.
uint32_t BigEndian32(const uint8_t* p) {
  return (uint32_t{p[0]} << 24) | (uint32_t{p[1]} << 16) | (uint32_t{p[2]} << 8) | p[3];
}

// Walks a JPEG's marker segments and entropy-coded scans up to EOI: truncation ends the walk
// early (libjpeg fills the missing rows with grey and only warns).
std::string JpegProblem(const uint8_t* data, size_t size) {
  size_t pos = 2;  // after SOI
  bool in_scan = false;
  while (pos < size) {
    if (in_scan) {
      // Entropy-coded data: FF00 is a stuffed byte, FFD0-FFD7 restart markers, FFFF fill.
      const uint8_t* next = static_cast<const uint8_t*>(std::memchr(data + pos, 0xFF, size - pos));
      if (next == nullptr) break;
      pos = static_cast<size_t>(next - data) + 1;
      while (pos < size && data[pos] == 0xFF) ++pos;
      if (pos >= size) break;
      const uint8_t code = data[pos];
      if (code == 0x00 || (code >= 0xD0 && code <= 0xD7)) {
        ++pos;
        continue;
      }
      in_scan = false;
      --pos;  // back to the FF of the marker
    }
    if (data[pos] != 0xFF) {
      // Stray bytes before a marker: libjpeg skips them too.
      const uint8_t* next = static_cast<const uint8_t*>(std::memchr(data + pos, 0xFF, size - pos));
      if (next == nullptr) break;
      pos = static_cast<size_t>(next - data);
    }
    while (pos < size && data[pos] == 0xFF) ++pos;
    if (pos >= size) break;
    const uint8_t code = data[pos++];
    if (code == 0xD9) return "";                                   // EOI
    if (code == 0x01 || (code >= 0xD0 && code <= 0xD8)) continue;  // no length
    if (pos + 2 > size) break;
    const int length = BigEndian16(data + pos);
    if (length < 2) return "JPEG segment with length " + std::to_string(length);
    if (pos + static_cast<size_t>(length) > size) break;
    pos += static_cast<size_t>(length);
    in_scan = code == 0xDA;  // SOS: entropy-coded data follows its header
  }
  return "JPEG data is truncated (no end-of-image marker after the last scan; " +
         std::to_string(size) + " bytes)";
}

// Walks a PNG's chunks from the signature to IEND.
std::string PngProblem(const uint8_t* data, size_t size) {
  size_t pos = 8;
  while (pos + 8 <= size) {
    const uint32_t length = BigEndian32(data + pos);
    const std::string type(reinterpret_cast<const char*>(data + pos + 4), 4);
    if (length > 0x7FFFFFFFu) return "PNG chunk '" + type + "' has an invalid length";
    if (pos + 12 + static_cast<size_t>(length) > size) break;
    if (type == "IEND") return "";
    pos += 12 + static_cast<size_t>(length);
  }
  return "PNG data is truncated (no IEND chunk; " + std::to_string(size) + " bytes)";
}

// Reads one whitespace-separated decimal header field of a binary PNM, skipping comments.
bool PnmField(const uint8_t* data, size_t size, size_t& pos, int64_t& value) {
  while (pos < size && (std::isspace(data[pos]) || data[pos] == '#')) {
    if (data[pos] == '#') {
      while (pos < size && data[pos] != '\n') ++pos;
    } else {
      ++pos;
    }
  }
  if (pos >= size || !std::isdigit(data[pos])) return false;
  value = 0;
  while (pos < size && std::isdigit(data[pos]) && value < (int64_t{1} << 40)) {
    value = value * 10 + (data[pos++] - '0');
  }
  return true;
}

// Binary PGM (P5) and PPM (P6): the header's width x height pixels must all be present.
std::string PnmProblem(const uint8_t* data, size_t size) {
  const int channels = data[1] == '5' ? 1 : 3;
  size_t pos = 2;
  int64_t width = 0, height = 0, maxval = 0;
  if (!PnmField(data, size, pos, width) || !PnmField(data, size, pos, height) ||
      !PnmField(data, size, pos, maxval) || pos >= size) {
    return "PNM header is incomplete";
  }
  ++pos;  // the single whitespace byte before the pixels
  const int64_t bytes = width * height * channels * (maxval > 255 ? 2 : 1);
  if (static_cast<int64_t>(size - pos) < bytes) {
    return "PNM data is truncated (" + std::to_string(size - pos) + " of " + std::to_string(bytes) +
           " pixel bytes)";
  }
  return "";
}

}  // namespace

bool IsImageFile(const std::filesystem::path& path) {
  static const char* const kExtensions[] = {".jpg",  ".jpeg", ".png", ".bmp", ".tif",
                                            ".tiff", ".pgm",  ".ppm", ".pnm", ".webp"};
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return std::find(std::begin(kExtensions), std::end(kExtensions), ext) != std::end(kExtensions);
}

std::string ImageDataProblem(const uint8_t* data, size_t size) {
  static const uint8_t kPngSignature[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1A, '\n'};
  if (size >= 2 && data[0] == 0xFF && data[1] == 0xD8) return JpegProblem(data, size);
  if (size >= 8 && std::equal(kPngSignature, kPngSignature + 8, data)) {
    return PngProblem(data, size);
  }
  if (size >= 3 && data[0] == 'P' && (data[1] == '5' || data[1] == '6')) {
    return PnmProblem(data, size);
  }
  return "";
}

void CheckImageDataComplete(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) {
    throw std::runtime_error("image '" + path + "' does not exist");
  }
  std::ifstream file(path, std::ios::binary);
  if (!file) throw std::runtime_error("image '" + path + "' cannot be read");
  const std::vector<uint8_t> bytes((std::istreambuf_iterator<char>(file)),
                                   std::istreambuf_iterator<char>());
  if (file.bad()) throw std::runtime_error("image '" + path + "' cannot be read");
  const std::string problem = ImageDataProblem(bytes.data(), bytes.size());
  if (!problem.empty()) throw std::runtime_error("image '" + path + "': " + problem);
}

}  // namespace loflat
