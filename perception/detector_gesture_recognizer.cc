// SPDX-License-Identifier: Apache-2.0
#include "perception/detector_gesture_recognizer.h"

#include <algorithm>
#include <string>
#include <utility>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"

namespace diverlink::perception {

absl::StatusOr<std::unique_ptr<DetectorGestureRecognizer>>
DetectorGestureRecognizer::Create(
    DetectorGestureOptions options,
    std::shared_ptr<const LoadedDetectorModel> model,
    std::shared_ptr<const LoadedDetectorModel> classifier) {
  if (model == nullptr) {
    return absl::InvalidArgumentError(
        "detector gesture recognizer: needs a model");
  }
  if (model->description.layout() == OUTPUT_LAYOUT_CLASSIFIER) {
    return absl::InvalidArgumentError(absl::StrCat(
        model->source,
        ": is a crop classifier (OUTPUT_LAYOUT_CLASSIFIER), not a gesture "
        "detector; it belongs to the region pipeline (gesture_model)"));
  }
  std::vector<std::optional<fsm::Gesture>> gestures;
  std::vector<bool> reported;
  for (const std::string& name : model->description.class_names()) {
    gestures.push_back(fsm::GestureFromName(name));
    reported.push_back(gestures.back().has_value());
  }
  if (std::find(reported.begin(), reported.end(), true) == reported.end()) {
    return absl::InvalidArgumentError(
        absl::StrCat(model->source,
                     ": class_names: none is a gesture (zero, one, two, "
                     "three, four, five, left, right, pic, ok)"));
  }
  // The classifier names each hand, so the detector only has to find them.
  const bool any_class = classifier != nullptr;
  auto boxes =
      OnnxBoxDetector::Create(std::move(model), std::move(reported), any_class);
  if (!boxes.ok()) return boxes.status();
  std::unique_ptr<GestureClassifier> rereader;
  if (classifier != nullptr) {
    auto created = GestureClassifier::Create(std::move(classifier));
    if (!created.ok()) return created.status();
    rereader = *std::move(created);
  }
  return std::unique_ptr<DetectorGestureRecognizer>(
      new DetectorGestureRecognizer(std::move(options), *std::move(boxes),
                                    std::move(gestures), std::move(rereader)));
}

DetectorGestureRecognizer::DetectorGestureRecognizer(
    DetectorGestureOptions options, OnnxBoxDetector boxes,
    std::vector<std::optional<fsm::Gesture>> gestures,
    std::unique_ptr<GestureClassifier> classifier)
    : options_(std::move(options)),
      boxes_(std::move(boxes)),
      gestures_(std::move(gestures)),
      classifier_(std::move(classifier)) {}

absl::StatusOr<std::vector<HandDetection>> DetectorGestureRecognizer::Recognize(
    const cv::Mat& bgr, absl::Time /*time*/) {
  absl::StatusOr<std::vector<ClassDetection>> found = boxes_.Detect(bgr);
  if (!found.ok()) return found.status();
  std::vector<HandCandidate> candidates;
  candidates.reserve(found->size());
  for (const ClassDetection& d : *found) {
    if (classifier_ == nullptr) {
      candidates.push_back({d.box, *gestures_[d.class_index], d.confidence});
      continue;
    }
    absl::StatusOr<HandCandidate> hand =
        classifier_->Classify(bgr, d.box, options_.reading);
    if (!hand.ok()) return hand.status();
    hand->confidence *= d.confidence;
    candidates.push_back(*hand);
  }
  return AssignSides(std::move(candidates), bgr.cols,
                     options_.min_same_class_gap);
}

}  // namespace diverlink::perception
