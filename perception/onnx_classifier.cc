// SPDX-License-Identifier: Apache-2.0

#include "perception/onnx_classifier.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include "absl/strings/str_cat.h"
#include "opencv2/core.hpp"

namespace diverlink::perception {

absl::Status CropSquare(const cv::Mat& image, const cv::Rect2f& box,
                        float crop_scale, cv::Mat& crop) {
  if (image.empty()) return absl::InvalidArgumentError("crop: empty image");
  if (!(box.width > 0 && box.height > 0 && std::isfinite(box.x) &&
        std::isfinite(box.y) && std::isfinite(box.width) &&
        std::isfinite(box.height))) {
    return absl::InvalidArgumentError(
        absl::StrCat("crop: box (", box.x, ", ", box.y, ", ", box.width, " x ",
                     box.height, ") has no area"));
  }
  if (!(crop_scale > 0 && std::isfinite(crop_scale))) {
    return absl::InvalidArgumentError(
        absl::StrCat("crop: crop_scale must be positive, not ", crop_scale));
  }
  // In double, as training/train_gesture.py computes it.
  const double side_f = std::floor(
      static_cast<double>(crop_scale) * std::max(box.width, box.height) + 0.5);
  const double cx = static_cast<double>(box.x) + box.width / 2.0;
  const double cy = static_cast<double>(box.y) + box.height / 2.0;
  // Beyond twice the image in any direction the square cannot touch it;
  // bounding the values first keeps the int conversions defined.
  if (side_f > 4.0 * (image.cols + image.rows)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "crop: box (", box.x, ", ", box.y, ", ", box.width, " x ", box.height,
        ") gives a square of ", side_f, " px, too large for the ", image.cols,
        "x", image.rows, " image"));
  }
  const double limit = 2.0 * (image.cols + image.rows) + side_f;
  if (std::abs(cx) > limit || std::abs(cy) > limit) {
    return absl::InvalidArgumentError(absl::StrCat(
        "crop: box (", box.x, ", ", box.y, ", ", box.width, " x ", box.height,
        ") is outside the ", image.cols, "x", image.rows, " image"));
  }
  const int side = std::max(1, static_cast<int>(side_f));
  const int x0 = static_cast<int>(std::floor(cx - side / 2.0 + 0.5));
  const int y0 = static_cast<int>(std::floor(cy - side / 2.0 + 0.5));
  const cv::Rect square(x0, y0, side, side);
  const cv::Rect inside = square & cv::Rect(0, 0, image.cols, image.rows);
  if (inside.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "crop: box (", box.x, ", ", box.y, ", ", box.width, " x ", box.height,
        ") is outside the ", image.cols, "x", image.rows, " image"));
  }
  cv::copyMakeBorder(image(inside), crop, inside.y - y0,
                     y0 + side - inside.br().y, inside.x - x0,
                     x0 + side - inside.br().x, cv::BORDER_REPLICATE);
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<OnnxClassifier>> OnnxClassifier::Create(
    std::shared_ptr<const LoadedDetectorModel> model) {
  if (model->description.layout() != OUTPUT_LAYOUT_CLASSIFIER) {
    return absl::InvalidArgumentError(absl::StrCat(
        model->source, ": is a detector (",
        OutputLayout_Name(model->description.layout()),
        "), not a crop classifier (OUTPUT_LAYOUT_CLASSIFIER); run it with "
        "OnnxDetector"));
  }
  absl::StatusOr<OnnxNetwork> network = OnnxNetwork::Create(std::move(model));
  if (!network.ok()) return network.status();
  return std::unique_ptr<OnnxClassifier>(
      new OnnxClassifier(*std::move(network)));
}

OnnxClassifier::OnnxClassifier(OnnxNetwork network)
    : network_(std::move(network)),
      crop_scale_(network_.model().description.crop_scale()) {}

absl::Status OnnxClassifier::Classify(const cv::Mat& bgr, const cv::Rect2f& box,
                                      std::vector<float>& probabilities,
                                      CropView view) {
  if (bgr.empty() || bgr.type() != CV_8UC3) {
    return absl::InvalidArgumentError(
        absl::StrCat(model().description.name(), ": needs a BGR8 image"));
  }
  if (absl::Status s = CropSquare(bgr, box, crop_scale_, crop_); !s.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat(model().description.name(), ": ", s.message()));
  }
  if (view == CropView::kMirrored) cv::flip(crop_, crop_, 1);
  if (absl::Status s = network_.Forward(crop_); !s.ok()) return s;
  const cv::Mat& out = network_.outputs()[0];
  const size_t n = static_cast<size_t>(model().description.class_names_size());
  if (out.total() != n || out.type() != CV_32F) {
    return absl::InternalError(absl::StrCat(model().source, ": the output has ",
                                            out.total(), " values for ", n,
                                            " classes"));
  }
  const float* p = out.ptr<float>();
  probabilities.assign(p, p + n);
  return absl::OkStatus();
}

}  // namespace diverlink::perception
