// SPDX-License-Identifier: Apache-2.0
#include "perception/gesture_classifier.h"

#include <algorithm>
#include <utility>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"

namespace diverlink::perception {

absl::StatusOr<std::unique_ptr<GestureClassifier>> GestureClassifier::Create(
    std::shared_ptr<const LoadedDetectorModel> model) {
  if (model == nullptr) {
    return absl::InvalidArgumentError("gesture classifier: needs a model");
  }
  const auto& names = model->description.class_names();
  bool gestures = names.size() == fsm::kGestureCount;
  for (int i = 0; gestures && i < names.size(); ++i) {
    gestures = names[i] == fsm::GestureName(static_cast<fsm::Gesture>(i));
  }
  if (!gestures) {
    return absl::InvalidArgumentError(absl::StrCat(
        model->source,
        ": class_names must be the ten gestures in gestures.md order (zero, "
        "one, two, three, four, five, left, right, pic, ok)"));
  }
  auto network = OnnxClassifier::Create(std::move(model));
  if (!network.ok()) return network.status();
  return std::unique_ptr<GestureClassifier>(
      new GestureClassifier(*std::move(network)));
}

absl::StatusOr<HandCandidate> GestureClassifier::Classify(const cv::Mat& bgr,
                                                          const cv::Rect2f& box,
                                                          HandReading reading) {
  if (absl::Status s = network_->Classify(bgr, box, probabilities_); !s.ok()) {
    return s;
  }
  if (reading == HandReading::kWithMirror) {
    if (absl::Status s =
            network_->Classify(bgr, box, mirrored_, CropView::kMirrored);
        !s.ok()) {
      return s;
    }
    std::swap(mirrored_[static_cast<size_t>(fsm::Gesture::kLeft)],
              mirrored_[static_cast<size_t>(fsm::Gesture::kRight)]);
    for (size_t g = 0; g < probabilities_.size(); ++g) {
      probabilities_[g] = (probabilities_[g] + mirrored_[g]) / 2;
    }
  }
  const auto best =
      std::max_element(probabilities_.begin(), probabilities_.end());
  return HandCandidate{
      box, static_cast<fsm::Gesture>(best - probabilities_.begin()), *best};
}

}  // namespace diverlink::perception
