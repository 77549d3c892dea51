// One fine window's rows copied out of a channels-last map: the gather shared by the step-by-step
// fine stage (GatherWindowsUnpadded) and the fused one (FusedFineStage).
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>

namespace loflat {

// The window x window taps (odd window) around the centre of coarse cell `cell` (row-major in a
// grid `coarse_width` wide, centre = cell coordinates * stride) of map `b` of `table`, rows of
// `row_bytes` bytes for [B, height, width] positions, into dst; taps outside the map give zero
// rows (zero bits are 0 in float32 and bf16). Plain row copies by bytes, cheaper than index_select
// followed by a masking multiply. Returns dst past the window's rows.
inline char* CopyWindowRows(const char* table, size_t row_bytes, int64_t height, int64_t width,
                            int64_t b, int64_t cell, int64_t coarse_width, int64_t stride,
                            int64_t window, char* dst) {
  const int64_t radius = window / 2;
  const int64_t yc = cell / coarse_width * stride, xc = cell % coarse_width * stride;
  for (int64_t dy = -radius; dy <= radius; ++dy) {
    for (int64_t dx = -radius; dx <= radius; ++dx, dst += row_bytes) {
      const int64_t y = yc + dy, x = xc + dx;
      if (y < 0 || y >= height || x < 0 || x >= width) {
        std::memset(dst, 0, row_bytes);
      } else {
        std::memcpy(dst, table + static_cast<size_t>((b * height + y) * width + x) * row_bytes,
                    row_bytes);
      }
    }
  }
  return dst;
}

}  // namespace loflat
