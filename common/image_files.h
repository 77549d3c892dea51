// Which files count as images: one list of extensions for every tool that walks a folder.
#pragma once

#include <filesystem>

namespace loflat {

// True if the extension (any case) is one that OpenCV's imread decodes in this build:
// .jpg .jpeg .png .bmp .tif .tiff .pgm .ppm .pnm .webp. Looks at the name only.
bool IsImageFile(const std::filesystem::path& path);

}  // namespace loflat
