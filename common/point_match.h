// One match of an image pair in original-image pixels (pixel centres at integer coordinates),
// as every matcher (LoFLAT, SIFT) hands it to evaluation and to the COLMAP front end.
#pragma once

namespace loflat {

struct PointMatch {
  float x0, y0;  // image 0
  float x1, y1;  // image 1
  float confidence;
};

}  // namespace loflat
