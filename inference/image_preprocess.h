// From any image (file or cv::Mat, grey or colour, any size) to the model's input, and back
// from model-input pixels to the original image's pixels.
#pragma once

#include <torch/torch.h>
#include <opencv2/core.hpp>
#include <string>

namespace loflat {

// Smallest model-input side accepted: 4 coarse cells, so a border of 2 cells can be removed
// and something remains.
constexpr int kMinModelSide = 32;

// Pixel-centre convention: integer coordinates are pixel centres (as cv::resize with
// INTER_LINEAR assumes), so original = (model + 0.5) * scale - 0.5 per axis. The model input may
// also be the resized image turned by quarter_turns x 90 degrees clockwise (a turn search for
// views the network would otherwise see upside down or sideways); the conversions undo it.
struct ImageTransform {
  cv::Size original;
  cv::Size model;         // the model input, after the turn
  int quarter_turns = 0;  // 0-3

  // The resized image before its turn.
  cv::Size resized() const {
    return quarter_turns % 2 == 0 ? model : cv::Size(model.height, model.width);
  }
  double scale_x() const { return static_cast<double>(original.width) / resized().width; }
  double scale_y() const { return static_cast<double>(original.height) / resized().height; }
  cv::Point2d ToOriginal(const cv::Point2d& model_px) const;
  cv::Point2d ToModel(const cv::Point2d& original_px) const;
  torch::Tensor ToOriginal(const torch::Tensor& model_px) const;  // [M, 2] float
};

// The model-input size for an image: longer side scaled to `resize_longer_side` (<= 0 keeps
// the size), then each side floored to a multiple of 8. Throws std::invalid_argument if the
// result is smaller than kMinModelSide.
cv::Size ModelInputSize(const cv::Size& original, int resize_longer_side);

struct PreparedImage {
  torch::Tensor image;  // [1, 1, h, w] float32 in [0, 1]
  ImageTransform transform;
};

// Grey conversion (colour, alpha, 16-bit and float inputs), resize (bilinear) and scaling to
// [0, 1]. `name` identifies the image in error messages.
// quarter_turns (0-3) then turns the resized image clockwise.
PreparedImage PrepareImage(const cv::Mat& image, int resize_longer_side,
                           const std::string& name = "image", int quarter_turns = 0);

// Reads an image file as 8-bit grey. Throws std::runtime_error naming the file if it is
// missing, empty or cannot be decoded.
cv::Mat ReadGreyImage(const std::string& path);

}  // namespace loflat
