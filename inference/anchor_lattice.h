// Subsampling a pair's matches by their anchor, the coarse cell of image 0 they were found at.
//
// Image-0 ends sit on the coarse cells' corners (CellToPixel), so every pair of an image places its
// matches on the same points of that image: a point of image 0 is one keypoint shared by all its
// pairs, the centre of a track. Keeping every stride-th cell in x and y keeps such tracks whole
// (each is seen by as many images as before) while there are stride^2 times fewer of them.
#pragma once

#include <vector>

#include "common/point_match.h"
#include "inference/image_preprocess.h"

namespace loflat {

// The matches whose image-0 end, mapped into the model input of `transform0`, is at a coarse
// cell whose x and y indices are both multiples of `stride`; all of them for stride <= 1. Order is
// kept. Ends are rounded to the nearest cell corner, so resizing round-off does not matter.
std::vector<PointMatch> KeepAnchoredOnLattice(std::vector<PointMatch> matches,
                                              const ImageTransform& transform0, int stride);

}  // namespace loflat
