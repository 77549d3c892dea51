// Where loflat_colmap_match gets the matches of an image pair from. The database pipeline only
// sees this interface, so it can be tested with planted matches and without LibTorch.
#pragma once

#include <string>
#include <vector>

#include "colmap/keypoint_merging.h"

namespace loflat {

class PairMatchSource {
 public:
  virtual ~PairMatchSource() = default;

  // Matches of images `a` and `b` (indices into the image list the source was built with), in
  // original-image pixels with pixel centres at integers.
  virtual std::vector<PointMatch> Match(int a, int b) = 0;

  // Original-image pixels per matching pixel for image `index` (the resize factor): sets the
  // default keypoint cell.
  virtual double PixelScale(int index) = 0;

  // An L2-normalised global descriptor of image `index` for retrieval pairs; empty if the source
  // has none.
  virtual std::vector<float> GlobalDescriptor(int index) = 0;

  // What produced the matches (model, weights, resize): a rerun on the same database resumes
  // only if this is unchanged.
  virtual std::string Fingerprint() const = 0;

  // How many images' per-image state (features) the source keeps at once; pairs are ordered so
  // that few images are computed twice.
  virtual int CacheCapacityImages() { return 1 << 30; }

  // Seconds spent so far in per-image work (feature extraction) and per-pair work (matching).
  virtual double ImageSeconds() const = 0;
  virtual double PairSeconds() const = 0;
};

}  // namespace loflat
