#include "training/training_plot.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <stdexcept>
#include <string>

namespace loflat {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

std::vector<std::string> SplitCsv(const std::string& line) {
  std::vector<std::string> cells;
  std::stringstream s(line);
  std::string cell;
  while (std::getline(s, cell, ',')) cells.push_back(cell);
  if (!line.empty() && line.back() == ',') cells.emplace_back();
  return cells;
}

std::vector<cv::Point2d> RunningMean(const std::vector<cv::Point2d>& points, size_t window) {
  std::vector<cv::Point2d> out;
  double sum = 0;
  for (size_t i = 0; i < points.size(); ++i) {
    sum += points[i].y;
    if (i >= window) sum -= points[i - window].y;
    out.push_back({points[i].x, sum / static_cast<double>(std::min(i + 1, window))});
  }
  return out;
}

struct Curve {
  std::string label;
  std::vector<cv::Point2d> points;
  cv::Scalar colour;
};

std::string Number(double v) {
  std::ostringstream s;
  s.precision(3);
  s << v;
  return s.str();
}

// One panel with axes from the data range, ticks, curves and a legend.
void DrawPanel(cv::Mat& canvas, const cv::Rect& area, const std::string& title,
               const std::vector<Curve>& curves) {
  double x0 = std::numeric_limits<double>::max(), x1 = -x0, y0 = x0, y1 = -x0;
  for (const auto& c : curves) {
    for (const auto& p : c.points) {
      x0 = std::min(x0, p.x), x1 = std::max(x1, p.x), y0 = std::min(y0, p.y),
      y1 = std::max(y1, p.y);
    }
  }
  cv::putText(canvas, title, {area.x + 4, area.y + 16}, cv::FONT_HERSHEY_SIMPLEX, 0.5, {0, 0, 0}, 1,
              cv::LINE_AA);
  const cv::Rect plot(area.x + 60, area.y + 26, area.width - 80, area.height - 56);
  cv::rectangle(canvas, plot, {0, 0, 0});
  if (x0 > x1) {
    cv::putText(canvas, "no data yet", {plot.x + 10, plot.y + 30}, cv::FONT_HERSHEY_SIMPLEX, 0.5,
                {80, 80, 80});
    return;
  }
  if (x1 == x0) x1 = x0 + 1;
  if (y1 == y0) y1 = y0 + 1;
  const double pad = 0.05 * (y1 - y0);
  y0 -= pad, y1 += pad;
  auto to_px = [&](const cv::Point2d& p) {
    return cv::Point(plot.x + static_cast<int>((p.x - x0) / (x1 - x0) * plot.width),
                     plot.y + plot.height - static_cast<int>((p.y - y0) / (y1 - y0) * plot.height));
  };
  for (int t = 0; t <= 4; ++t) {
    const double y = y0 + (y1 - y0) * t / 4, x = x0 + (x1 - x0) * t / 4;
    const cv::Point py = to_px({x0, y}), px = to_px({x, y0});
    cv::line(canvas, py, {py.x + plot.width, py.y}, {225, 225, 225});
    cv::putText(canvas, Number(y), {area.x + 2, py.y + 4}, cv::FONT_HERSHEY_SIMPLEX, 0.35,
                {0, 0, 0});
    // Steps are whole numbers: printed in full and centred, kept inside the canvas.
    const std::string step = std::to_string(std::lround(x));
    const int width = cv::getTextSize(step, cv::FONT_HERSHEY_SIMPLEX, 0.35, 1, nullptr).width;
    const int left = std::min(px.x - width / 2, canvas.cols - width - 2);
    cv::putText(canvas, step, {left, plot.y + plot.height + 14}, cv::FONT_HERSHEY_SIMPLEX, 0.35,
                {0, 0, 0});
  }
  cv::putText(canvas, "step", {plot.x + plot.width - 30, plot.y + plot.height + 28},
              cv::FONT_HERSHEY_SIMPLEX, 0.4, {0, 0, 0});
  int legend_y = plot.y + 14;
  for (const auto& c : curves) {
    for (size_t i = 1; i < c.points.size(); ++i) {
      cv::line(canvas, to_px(c.points[i - 1]), to_px(c.points[i]), c.colour, 2, cv::LINE_AA);
    }
    if (c.points.size() == 1) cv::circle(canvas, to_px(c.points[0]), 3, c.colour, cv::FILLED);
    cv::line(canvas, {plot.x + plot.width - 150, legend_y - 4},
             {plot.x + plot.width - 130, legend_y - 4}, c.colour, 2);
    cv::putText(canvas, c.label, {plot.x + plot.width - 125, legend_y}, cv::FONT_HERSHEY_SIMPLEX,
                0.4, {0, 0, 0}, 1, cv::LINE_AA);
    legend_y += 16;
  }
}

}  // namespace

std::vector<cv::Point2d> TrainingLog::Series(const std::string& column) const {
  const auto it = std::find(columns.begin(), columns.end(), column);
  if (it == columns.end()) throw std::runtime_error("training log has no column '" + column + "'");
  const size_t index = static_cast<size_t>(it - columns.begin());
  std::vector<cv::Point2d> points;
  for (const auto& row : rows) {
    if (index < row.size() && std::isfinite(row[index])) points.push_back({row[0], row[index]});
  }
  return points;
}

TrainingLog ReadTrainingLog(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error("cannot read training log '" + path + "'");
  TrainingLog log;
  std::string line;
  if (!std::getline(in, line)) throw std::runtime_error("training log '" + path + "' is empty");
  log.columns = SplitCsv(line);
  if (log.columns.empty() || log.columns[0] != "step") {
    throw std::runtime_error("training log '" + path + "' does not start with a 'step' column");
  }
  for (int number = 2; std::getline(in, line); ++number) {
    if (line.empty()) continue;
    std::vector<double> row;
    for (const auto& cell : SplitCsv(line)) {
      char* end = nullptr;
      const double v = cell.empty() ? kNaN : std::strtod(cell.c_str(), &end);
      if (!cell.empty() && *end != '\0') {
        throw std::runtime_error(path + ":" + std::to_string(number) + ": not a number: '" + cell +
                                 "'");
      }
      row.push_back(v);
    }
    log.rows.push_back(std::move(row));
  }
  return log;
}

cv::Mat PlotTrainingLog(const TrainingLog& log, const std::string& title) {
  cv::Mat canvas(760, 1000, CV_8UC3, cv::Scalar(255, 255, 255));
  cv::putText(canvas, title, {10, 24}, cv::FONT_HERSHEY_SIMPLEX, 0.6, {0, 0, 0}, 1, cv::LINE_AA);
  const size_t window = std::max<size_t>(1, log.rows.size() / 50);
  DrawPanel(canvas, {0, 34, 1000, 360},
            "training loss (running mean of " + std::to_string(window) + " steps)",
            {{"total", RunningMean(log.Series("loss"), window), {40, 40, 40}},
             {"coarse", RunningMean(log.Series("loss_coarse"), window), {200, 80, 20}},
             {"fine", RunningMean(log.Series("loss_fine"), window), {20, 140, 20}}});
  DrawPanel(canvas, {0, 394, 1000, 360}, "validation (fixed pairs)",
            {{"precision @3px", log.Series("val_precision"), {200, 80, 20}},
             {"recall", log.Series("val_recall"), {20, 140, 20}},
             {"F1", log.Series("val_f1"), {40, 40, 40}},
             {"EPE px (/10)",
              [&] {
                auto epe = log.Series("val_epe_px");
                for (auto& p : epe) p.y /= 10.0;
                return epe;
              }(),
              {30, 30, 220}}});
  return canvas;
}

}  // namespace loflat
