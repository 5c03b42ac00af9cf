// SPDX-License-Identifier: Apache-2.0
#include "perception/region_gesture_recognizer.h"

#include <utility>

#include "absl/status/status.h"

namespace diverlink::perception {

absl::StatusOr<std::unique_ptr<RegionGestureRecognizer>>
RegionGestureRecognizer::Create(
    RegionGestureOptions options, std::shared_ptr<const ContourBank> bank,
    std::shared_ptr<const LoadedDetectorModel> classifier) {
  if (bank == nullptr) {
    return absl::InvalidArgumentError(
        "region gesture recognizer: needs a contour bank");
  }
  auto gestures = GestureClassifier::Create(std::move(classifier));
  if (!gestures.ok()) return gestures.status();
  return std::unique_ptr<RegionGestureRecognizer>(new RegionGestureRecognizer(
      std::move(options), std::move(bank), *std::move(gestures)));
}

RegionGestureRecognizer::RegionGestureRecognizer(
    RegionGestureOptions options, std::shared_ptr<const ContourBank> bank,
    std::unique_ptr<GestureClassifier> classifier)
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
    absl::StatusOr<HandCandidate> hand = classifier_->Classify(bgr, region.box);
    if (!hand.ok()) return hand.status();
    if (hand->confidence >= options_.min_confidence) {
      candidates.push_back(*hand);
    }
  }
  std::vector<HandDetection> hands =
      AssignSides(std::move(candidates), bgr.cols, options_.min_same_class_gap);
  std::vector<cv::Rect2f> boxes;
  for (const HandDetection& h : hands) boxes.push_back(h.box);
  selector_.Remember(boxes, time);
  return hands;
}

}  // namespace diverlink::perception
