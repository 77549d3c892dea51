// The matcher behind a loflat_colmap_match run, as the run sees it: its PairMatchSource, the
// model input sizes and memory it needs (checked before anything is written), and the image list
// it is given once the database is registered. The tool implements it over LoflatMatchSource, a
// test over planted matches.
#pragma once

#include <opencv2/core/types.hpp>
#include <string>
#include <vector>

#include "colmap/pair_match_source.h"
#include "common/memory_budget.h"

namespace loflat {

class MatchingBackend {
 public:
  virtual ~MatchingBackend() = default;

  virtual PairMatchSource& source() = 0;

  // The model input size of an image of `original` size as it will be matched; throws
  // std::invalid_argument if the image is too small for the model.
  virtual cv::Size ModelSize(const cv::Size& original) const = 0;
  // The model input size if it were matched with longer side at most `resize`; throws
  // std::invalid_argument if the image is too small at that size.
  virtual cv::Size ModelSizeAt(const cv::Size& original, int resize) const = 0;
  // What EstimatePairPeakBytes needs to know of the matcher.
  virtual PairMemoryModel MemoryModel() const = 0;

  // The sizes of the images to be matched, before the database is written (they may change the
  // source's fingerprint).
  virtual void DeclareImageSizes(const std::vector<cv::Size>& sizes) = 0;
  // Full paths of the database's images, in the order the source's indices refer to.
  virtual void SetImagePaths(std::vector<std::string> paths) = 0;
};

}  // namespace loflat
