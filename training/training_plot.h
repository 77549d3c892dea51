// A picture of a training run from its log.csv: losses and validation figures against steps.
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace loflat {

struct TrainingLog {
  std::vector<std::string> columns;
  std::vector<std::vector<double>> rows;  // NaN for empty cells
  // Values of `column` as (step, value) pairs, skipping empty cells; throws if unknown.
  std::vector<cv::Point2d> Series(const std::string& column) const;
};

// Reads a CSV with a header line (first column "step"). Throws naming the file and line.
TrainingLog ReadTrainingLog(const std::string& path);

// Two panels: training losses (total, coarse, fine; smoothed with a running mean) and
// validation precision, recall, F1 and end-point error, with axes and a legend.
cv::Mat PlotTrainingLog(const TrainingLog& log, const std::string& title);

}  // namespace loflat
