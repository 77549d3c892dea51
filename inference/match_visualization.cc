#include "inference/match_visualization.h"

#include <algorithm>
#include <opencv2/imgproc.hpp>

namespace loflat {
namespace {

cv::Mat ToBgr(const cv::Mat& image) {
  cv::Mat bgr;
  if (image.channels() == 1) {
    cv::cvtColor(image, bgr, cv::COLOR_GRAY2BGR);
  } else if (image.channels() == 4) {
    cv::cvtColor(image, bgr, cv::COLOR_BGRA2BGR);
  } else {
    bgr = image.clone();
  }
  if (bgr.depth() != CV_8U) bgr.convertTo(bgr, CV_8U, bgr.depth() == CV_16U ? 1.0 / 257 : 255.0);
  return bgr;
}

cv::Scalar ConfidenceColour(float confidence) {
  static const cv::Mat lut = [] {
    cv::Mat ramp(1, 256, CV_8U);
    for (int i = 0; i < 256; ++i) ramp.at<uint8_t>(0, i) = static_cast<uint8_t>(i);
    cv::Mat coloured;
    cv::applyColorMap(ramp, coloured, cv::COLORMAP_TURBO);
    return coloured;
  }();
  const int index = std::clamp(static_cast<int>(confidence * 255.0f + 0.5f), 0, 255);
  const cv::Vec3b c = lut.at<cv::Vec3b>(0, index);
  return {static_cast<double>(c[0]), static_cast<double>(c[1]), static_cast<double>(c[2])};
}

}  // namespace

cv::Mat DrawMatches(const cv::Mat& image0, const cv::Mat& image1,
                    const std::vector<PointMatch>& matches, const std::string& caption,
                    int max_height) {
  const int height = std::min(max_height, std::max(image0.rows, image1.rows));
  const double s0 = static_cast<double>(height) / image0.rows;
  const double s1 = static_cast<double>(height) / image1.rows;
  cv::Mat a, b;
  cv::resize(ToBgr(image0), a, cv::Size(), s0, s0, cv::INTER_AREA);
  cv::resize(ToBgr(image1), b, cv::Size(), s1, s1, cv::INTER_AREA);

  constexpr int kGap = 10, kHeader = 34, kBar = 16;
  const int width = a.cols + kGap + b.cols;
  cv::Mat canvas(kHeader + std::max(a.rows, b.rows) + kBar + 4, width, CV_8UC3,
                 cv::Scalar(255, 255, 255));
  a.copyTo(canvas(cv::Rect(0, kHeader, a.cols, a.rows)));
  b.copyTo(canvas(cv::Rect(a.cols + kGap, kHeader, b.cols, b.rows)));

  // Low-confidence matches first so that the confident ones are drawn on top.
  std::vector<const PointMatch*> order;
  for (const auto& m : matches) order.push_back(&m);
  std::sort(order.begin(), order.end(),
            [](const PointMatch* l, const PointMatch* r) { return l->confidence < r->confidence; });
  for (const PointMatch* m : order) {
    const cv::Point2d p0(m->x0 * s0, m->y0 * s0 + kHeader);
    const cv::Point2d p1(m->x1 * s1 + a.cols + kGap, m->y1 * s1 + kHeader);
    const cv::Scalar colour = ConfidenceColour(m->confidence);
    cv::line(canvas, p0, p1, colour, 1, cv::LINE_AA);
    cv::circle(canvas, p0, 2, colour, cv::FILLED, cv::LINE_AA);
    cv::circle(canvas, p1, 2, colour, cv::FILLED, cv::LINE_AA);
  }

  cv::putText(canvas, caption, cv::Point(6, 23), cv::FONT_HERSHEY_SIMPLEX, 0.6, cv::Scalar(0, 0, 0),
              1, cv::LINE_AA);
  // Colour bar: confidence 0 (left) to 1 (right).
  const int bar_y = canvas.rows - kBar - 2, bar_x = 60, bar_w = std::max(10, width - 2 * bar_x);
  for (int x = 0; x < bar_w; ++x) {
    cv::line(canvas, {bar_x + x, bar_y}, {bar_x + x, bar_y + kBar - 4},
             ConfidenceColour(static_cast<float>(x) / (bar_w - 1)));
  }
  cv::putText(canvas, "conf 0", {4, bar_y + 11}, cv::FONT_HERSHEY_SIMPLEX, 0.4, {0, 0, 0});
  cv::putText(canvas, "1", {bar_x + bar_w + 6, bar_y + 11}, cv::FONT_HERSHEY_SIMPLEX, 0.4,
              {0, 0, 0});
  return canvas;
}

}  // namespace loflat
