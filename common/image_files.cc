#include "common/image_files.h"

#include <algorithm>
#include <cctype>
#include <iterator>
#include <string>

namespace loflat {

bool IsImageFile(const std::filesystem::path& path) {
  static const char* const kExtensions[] = {".jpg",  ".jpeg", ".png", ".bmp", ".tif",
                                            ".tiff", ".pgm",  ".ppm", ".pnm", ".webp"};
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return std::find(std::begin(kExtensions), std::end(kExtensions), ext) != std::end(kExtensions);
}

}  // namespace loflat
