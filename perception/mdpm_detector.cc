// SPDX-License-Identifier: Apache-2.0

#include "perception/mdpm_detector.h"

#include <optional>

namespace diverlink::perception {

absl::StatusOr<std::vector<Detection>> MdpmDiverDetector::Detect(
    const cv::Mat& bgr, absl::Time time) {
  if (bgr.empty() || bgr.type() != CV_8UC3)
    return absl::InvalidArgumentError("MDPM needs a BGR8 image");
  std::vector<Detection> found;
  if (std::optional<MdpmDetection> d = tracker_.Process(bgr, time)) {
    found.push_back({cv::Rect2f(d->box), ObjectClass::kDiver, d->confidence});
  }
  return found;
}

}  // namespace diverlink::perception
