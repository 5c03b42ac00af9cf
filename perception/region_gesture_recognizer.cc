// SPDX-License-Identifier: Apache-2.0
#include "perception/region_gesture_recognizer.h"

#include <algorithm>
#include <utility>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"

namespace diverlink::perception {

absl::StatusOr<std::unique_ptr<RegionGestureRecognizer>>
RegionGestureRecognizer::Create(
    RegionGestureOptions options, std::shared_ptr<const ContourBank> bank,
    std::shared_ptr<const LoadedDetectorModel> classifier) {
  if (bank == nullptr || classifier == nullptr) {
    return absl::InvalidArgumentError(
        "region gesture recognizer: needs a contour bank and a classifier");
  }
  const auto& names = classifier->description.class_names();
  bool gestures = names.size() == fsm::kGestureCount;
  for (int i = 0; gestures && i < names.size(); ++i) {
    gestures = names[i] == fsm::GestureName(static_cast<fsm::Gesture>(i));
  }
  if (!gestures) {
    return absl::InvalidArgumentError(absl::StrCat(
        classifier->source,
        ": class_names must be the ten gestures in gestures.md order (zero, "
        "one, two, three, four, five, left, right, pic, ok)"));
  }
  auto onnx = OnnxClassifier::Create(std::move(classifier));
  if (!onnx.ok()) return onnx.status();
  return std::unique_ptr<RegionGestureRecognizer>(new RegionGestureRecognizer(
      std::move(options), std::move(bank), *std::move(onnx)));
}

RegionGestureRecognizer::RegionGestureRecognizer(
    RegionGestureOptions options, std::shared_ptr<const ContourBank> bank,
    std::unique_ptr<OnnxClassifier> classifier)
    : options_(std::move(options)),
      selector_(options_.regions, std::move(bank)),
      classifier_(std::move(classifier)) {}

absl::StatusOr<std::vector<HandDetection>> RegionGestureRecognizer::Recognize(
    const cv::Mat& bgr, absl::Time time) {
  auto regions = selector_.Select(bgr, time);
  if (!regions.ok()) return regions.status();
  regions_ = *std::move(regions);
  std::vector<HandCandidate> candidates;
  for (const HandRegion& region : regions_) {
    if (absl::Status s = classifier_->Classify(bgr, region.box, probabilities_);
        !s.ok()) {
      return s;
    }
    const auto best =
        std::max_element(probabilities_.begin(), probabilities_.end());
    if (*best < options_.min_confidence) continue;
    candidates.push_back(
        {region.box, static_cast<fsm::Gesture>(best - probabilities_.begin()),
         *best});
  }
  std::vector<HandDetection> hands =
      AssignSides(std::move(candidates), bgr.cols, options_.min_same_class_gap);
  std::vector<cv::Rect2f> boxes;
  for (const HandDetection& h : hands) boxes.push_back(h.box);
  selector_.Remember(boxes, time);
  return hands;
}

}  // namespace diverlink::perception
