// SPDX-License-Identifier: Apache-2.0
//
// The gesture of one hand whose box is known: a crop classifier of the ten
// gestures (the paper's 32x32 CNN, models/gesture-cnn, run through
// onnx_classifier.h) reads the crop around the box and names its most
// probable gesture. Pipeline A classifies its colour regions with it; the
// detector pipeline may re-read its boxes with it, and by default reads
// each box twice, as seen and mirrored (HandReading).
//
// Owns its network and buffers: one instance per session, not thread-safe.

#ifndef DIVERLINK_PERCEPTION_GESTURE_CLASSIFIER_H_
#define DIVERLINK_PERCEPTION_GESTURE_CLASSIFIER_H_

#include <memory>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "opencv2/core.hpp"
#include "perception/gesture_recognizer.h"
#include "perception/onnx_classifier.h"

namespace diverlink::perception {

// How many views of a hand's crop are read.
enum class HandReading {
  kAsSeen,
  // The mean of the crop's probabilities and its mirror image's, with the
  // mirror's left and right swapped: a mirrored hand shows the other thumb
  // direction, and the other eight gestures are mirror-invariant. Costs a
  // second run of the network.
  kWithMirror,
};

class GestureClassifier {
 public:
  // INVALID_ARGUMENT, naming the model's source, when `model` is not a crop
  // classifier whose class_names are the ten gestures in gestures.md order
  // (zero, one, ..., ok) or its network cannot be built.
  static absl::StatusOr<std::unique_ptr<GestureClassifier>> Create(
      std::shared_ptr<const LoadedDetectorModel> model);

  // The hand in `box` of the BGR8 frame `bgr`: the box, the most probable
  // gesture and its probability, read as `reading` says.
  // OnnxClassifier::Classify's errors.
  absl::StatusOr<HandCandidate> Classify(
      const cv::Mat& bgr, const cv::Rect2f& box,
      HandReading reading = HandReading::kAsSeen);

  const LoadedDetectorModel& model() const { return network_->model(); }

 private:
  explicit GestureClassifier(std::unique_ptr<OnnxClassifier> network)
      : network_(std::move(network)) {}

  std::unique_ptr<OnnxClassifier> network_;
  std::vector<float> probabilities_;  // Reused.
  std::vector<float> mirrored_;       // Reused.
};

}  // namespace diverlink::perception

#endif  // DIVERLINK_PERCEPTION_GESTURE_CLASSIFIER_H_
