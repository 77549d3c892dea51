// Pictures of loflat_reconstruct's report (OpenCV drawing): cumulative pose-error curves of the
// matchers, and a top view of the ground-truth cameras against the Sim3-aligned reconstruction.
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "evaluation/scene_cameras.h"
#include "sfm/colmap_model.h"
#include "sfm/model_evaluation.h"

namespace loflat {

struct ErrorCurve {
  std::string label;
  std::vector<double> errors;  // degrees; non-finite = failure (never recalled)
};

// BGR colour of the k-th curve or matcher (a fixed palette that avoids the GT's green).
cv::Scalar PlotColour(int k);

// Fraction of `errors` (failures included in the count) that are <= x.
double RecallAt(const std::vector<double>& errors, double x);

// Recall (fraction of pairs with error <= x) against x in [0, max_error] degrees, one curve per
// matcher in PlotColour(k), with axes, ticks and a legend.
cv::Mat DrawErrorCurves(const std::vector<ErrorCurve>& curves, double max_error = 20.0,
                        cv::Size size = {720, 480});

// Rows: the picture's right, up (vertical) and north directions in GT world coordinates
// (orthonormal; seen from above, right x north = up). Up is minus the mean of the GT cameras'
// image-down axes (photos are taken upright); right is world x made horizontal. For a GT world
// whose y axis points down (the camera convention) this is the x-z plane.
Eigen::Matrix3d TopViewFrame(const std::vector<SceneCamera>& gt);

// Top view on the horizontal plane of TopViewFrame: GT cameras (green) and the registered cameras
// mapped by the evaluation's Sim3 (in `colour`), each a dot with a short stroke along its viewing
// direction, joined by a grey line; up to `max_points` of the model's points (a regular subsample,
// mapped by the Sim3). Without an alignment only the GT is drawn, with a note.
cv::Mat DrawTopView(const std::vector<SceneCamera>& gt, const ColmapModel& model,
                    const ModelEvaluation& evaluation, const std::string& title, cv::Scalar colour,
                    int max_points = 5000, cv::Size size = {720, 720});

// Writes a PNG; throws std::runtime_error naming the file if it cannot.
void WritePng(const cv::Mat& image, const std::string& path);

}  // namespace loflat
