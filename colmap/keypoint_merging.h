// Keypoint merging: turns per-pair dense matches into per-image keypoints shared across pairs, so
// that COLMAP's correspondence graph links them into tracks longer than two views
// (../shared/docs/COLMAP_INTEGRATION.md §0.2, §8: without it the 3.8 mapper fails).
//
// Each image is cut into square cells of its own size (in its own pixels). Every match end falls
// into one cell; one cell is one keypoint, whose position is the confidence-weighted mean of the
// sub-pixel positions of the matches that were kept in it (never the cell centre: §8 measured the
// mean to be ~10x more accurate than the centre at a 1-px cell).
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <map>
#include <unordered_map>
#include <vector>

#include "colmap/keypoint_types.h"
#include "common/point_match.h"

namespace loflat {

class KeypointMerger {
 public:
  // Cell size of `image` in its own pixels (> 0, finite). Must be set before the image is used.
  // Setting it again to the same value is a no-op; changing it once the image has keypoints
  // throws, since the existing cells would no longer mean anything.
  void SetCellSize(uint32_t image, double cell_px);

  // Adds the matches of pair (a, b) (a != b, in either order) and returns, for each match kept,
  // (keypoint index in a, keypoint index in b).
  //
  // Cells: ix = floor(x / cell), iy = floor(y / cell), with x, y in the matcher's pixel-centre
  // convention (so with cell 1, cell 0 spans [0, 1) between the centres of pixels 0 and 1).
  // Matches are made one-to-one per pair by cell (hloc's rule): for each cell on side a keep its
  // most confident match, the same on side b, and keep the matches that survive both (ties: the
  // earlier match). Only kept matches create keypoints (index = order of creation, stable) and
  // add to the position sums; weight = max(confidence, 1e-6). Kept matches come in input order;
  // `kept_rows`, when given, receives their row in `matches` (for verification on raw positions).
  // Throws std::invalid_argument on a == b, non-finite values or cells beyond the int32 range, and
  // std::logic_error when a cell size is missing.
  IndexPairs AddPair(uint32_t a, uint32_t b, const std::vector<PointMatch>& matches,
                     std::vector<uint32_t>* kept_rows = nullptr);

  // Confidence-weighted mean positions, one per keypoint index, in COLMAP's convention (+0.5).
  // Empty for an unknown image.
  Keypoints2D Keypoints(uint32_t image) const;

  size_t NumKeypoints(uint32_t image) const;
  double CellSize(uint32_t image) const;  // 0 if not set
  std::vector<uint32_t> Images() const;   // images with a cell size, ascending

  // Versioned little-endian state of one image, for resumable runs: magic "LFKM", uint32 version
  // (1), uint32 image id, double cell size, uint64 keypoint count, then per keypoint int32 ix,
  // int32 iy, double weight sum, double weighted x sum, double weighted y sum (pixel-centre
  // convention). RestoreImage replaces all state of `image`; afterwards AddPair continues exactly
  // as if the run had never stopped. Corrupt, short or foreign blobs throw std::runtime_error.
  std::vector<uint8_t> SerializeImage(uint32_t image) const;
  void RestoreImage(uint32_t image, const std::vector<uint8_t>& blob);

  // Drops an image's state (e.g. once its keypoints are written and it has no pairs left).
  void Forget(uint32_t image) { images_.erase(image); }

 private:
  struct Cell {
    int32_t ix, iy;
    double weight, wx, wy;  // sums over kept matches
  };
  struct ImageState {
    double cell_px = 0.0;
    std::vector<Cell> cells;                     // by keypoint index
    std::unordered_map<uint64_t, uint32_t> map;  // packed (ix, iy) -> keypoint index
  };

  ImageState& StateFor(uint32_t image);

  std::map<uint32_t, ImageState> images_;
};

// Matches of (a, b) and of (b, a) with its ends swapped back to (a, b), as one list for AddPair,
// which resolves the duplicates one-to-one (LoFTR refines only its second image, so the union
// gives sub-pixel measurements on both sides).
std::vector<PointMatch> UnionBidirectional(const std::vector<PointMatch>& ab,
                                           const std::vector<PointMatch>& ba_swapped);

}  // namespace loflat
