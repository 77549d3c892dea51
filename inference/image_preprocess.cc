#include "inference/image_preprocess.h"

#include <cmath>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

#include "common/image_files.h"

namespace loflat {
namespace {

cv::Mat ToGrey8(const cv::Mat& image, const std::string& name) {
  cv::Mat grey;
  switch (image.channels()) {
    case 1:
      grey = image;
      break;
    case 3:
      cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY);
      break;
    case 4:
      cv::cvtColor(image, grey, cv::COLOR_BGRA2GRAY);
      break;
    default:
      throw std::invalid_argument(name + ": unsupported channel count " +
                                  std::to_string(image.channels()));
  }
  if (grey.depth() == CV_8U) return grey;
  cv::Mat out;
  switch (grey.depth()) {
    case CV_16U:
      grey.convertTo(out, CV_8U, 1.0 / 257.0);
      break;
    case CV_32F:
    case CV_64F:
      grey.convertTo(out, CV_8U, 255.0);
      break;  // float images are taken as [0, 1]
    default:
      grey.convertTo(out, CV_8U);
      break;
  }
  return out;
}

// A point of a frame of `size` turned 90 degrees clockwise: (x, y) -> (h - 1 - y, x).
cv::Point2d TurnClockwise(const cv::Point2d& p, const cv::Size& size) {
  return {size.height - 1 - p.y, p.x};
}

// The inverse: (x, y) of the turned frame of `turned` size -> (y, w' - 1 - x).
cv::Point2d TurnCounterClockwise(const cv::Point2d& p, const cv::Size& turned) {
  return {p.y, turned.width - 1 - p.x};
}

cv::Size Swapped(const cv::Size& size) {
  return {size.height, size.width};
}

}  // namespace

cv::Point2d ImageTransform::ToOriginal(const cv::Point2d& model_px) const {
  cv::Point2d p = model_px;
  cv::Size frame = model;
  for (int k = 0; k < quarter_turns; ++k) {
    p = TurnCounterClockwise(p, frame);
    frame = Swapped(frame);
  }
  return {(p.x + 0.5) * scale_x() - 0.5, (p.y + 0.5) * scale_y() - 0.5};
}

cv::Point2d ImageTransform::ToModel(const cv::Point2d& original_px) const {
  cv::Point2d p{(original_px.x + 0.5) / scale_x() - 0.5, (original_px.y + 0.5) / scale_y() - 0.5};
  cv::Size frame = resized();
  for (int k = 0; k < quarter_turns; ++k) {
    p = TurnClockwise(p, frame);
    frame = Swapped(frame);
  }
  return p;
}

torch::Tensor ImageTransform::ToOriginal(const torch::Tensor& model_px) const {
  torch::Tensor p = model_px;
  cv::Size frame = model;
  for (int k = 0; k < quarter_turns; ++k) {
    p = torch::stack({p.select(1, 1), (frame.width - 1) - p.select(1, 0)}, 1);
    frame = Swapped(frame);
  }
  const torch::Tensor scale =
      torch::tensor({scale_x(), scale_y()}, torch::kFloat64).to(model_px.dtype()).view({1, 2});
  return (p + 0.5) * scale - 0.5;
}

cv::Size ModelInputSize(const cv::Size& original, int resize_longer_side) {
  if (original.width <= 0 || original.height <= 0) {
    throw std::invalid_argument("image has no pixels");
  }
  double width = original.width, height = original.height;
  if (resize_longer_side > 0) {
    const double s = static_cast<double>(resize_longer_side) / std::max(width, height);
    width = std::round(width * s);
    height = std::round(height * s);
  }
  const cv::Size size(static_cast<int>(width) / 8 * 8, static_cast<int>(height) / 8 * 8);
  if (size.width < kMinModelSide || size.height < kMinModelSide) {
    throw std::invalid_argument("image of " + std::to_string(original.width) + "x" +
                                std::to_string(original.height) + " gives a model input of " +
                                std::to_string(size.width) + "x" + std::to_string(size.height) +
                                ", below the minimum of " + std::to_string(kMinModelSide) +
                                " px per side");
  }
  return size;
}

PreparedImage PrepareImage(const cv::Mat& image, int resize_longer_side, const std::string& name,
                           int quarter_turns) {
  if (image.empty()) throw std::invalid_argument(name + ": empty image");
  if (quarter_turns < 0 || quarter_turns > 3) {
    throw std::invalid_argument(name + ": quarter turns must be 0-3, not " +
                                std::to_string(quarter_turns));
  }
  const cv::Mat grey = ToGrey8(image, name);
  PreparedImage prepared;
  prepared.transform.original = grey.size();
  try {
    prepared.transform.model = ModelInputSize(grey.size(), resize_longer_side);
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(name + ": " + e.what());
  }
  cv::Mat resized;
  if (prepared.transform.model == grey.size()) {
    resized = grey;
  } else {
    cv::resize(grey, resized, prepared.transform.model, 0, 0, cv::INTER_LINEAR);
  }
  if (quarter_turns > 0) {
    constexpr cv::RotateFlags kTurns[] = {cv::ROTATE_90_CLOCKWISE, cv::ROTATE_180,
                                          cv::ROTATE_90_COUNTERCLOCKWISE};
    cv::Mat turned;
    cv::rotate(resized, turned, kTurns[quarter_turns - 1]);
    resized = turned;
    prepared.transform.quarter_turns = quarter_turns;
    prepared.transform.model = resized.size();
  }
  cv::Mat as_float;
  resized.convertTo(as_float, CV_32F, 1.0 / 255.0);
  prepared.image =
      torch::from_blob(as_float.data, {1, 1, as_float.rows, as_float.cols}, torch::kFloat32)
          .clone();
  return prepared;
}

cv::Mat ReadGreyImage(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) {
    throw std::runtime_error("image '" + path + "' does not exist or is not a file");
  }
  if (std::filesystem::file_size(path, ec) == 0) {
    throw std::runtime_error("image '" + path + "' is empty (0 bytes)");
  }
  // Decoders accept truncated JPEGs with a warning only; refuse them by name.
  CheckImageDataComplete(path);
  // Pixels as stored, EXIF orientation ignored: COLMAP measures sizes and keypoints that way.
  cv::Mat image = cv::imread(path, cv::IMREAD_GRAYSCALE | cv::IMREAD_IGNORE_ORIENTATION);
  if (image.empty()) throw std::runtime_error("image '" + path + "' cannot be decoded");
  return image;
}

}  // namespace loflat
