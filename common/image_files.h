// Which files count as images: one list of extensions for every tool that walks a folder, and a
// cheap check that an image file's data is complete (decoders only warn about truncation).
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string>

namespace loflat {

// True if the extension (any case) is one that OpenCV's imread decodes in this build:
// .jpg .jpeg .png .bmp .tif .tiff .pgm .ppm .pnm .webp. Looks at the name only.
bool IsImageFile(const std::filesystem::path& path);

// Why the bytes of an image file are incomplete or malformed, or "" if they look whole. JPEG:
// the marker segments parse and an EOI marker (FFD9) follows the last scan; PNG: the chunks
// parse from the signature to an IEND chunk; binary PGM/PPM: the header's pixels are all there.
// Other formats (and data with no known signature) give "": the decoder judges them.
std::string ImageDataProblem(const uint8_t* data, size_t size);

// Reads the file and throws std::runtime_error naming it if ImageDataProblem finds a fault, or
// if it does not exist or cannot be read. One sequential read, no decoding.
void CheckImageDataComplete(const std::string& path);

}  // namespace loflat
