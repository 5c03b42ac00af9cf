// SPDX-License-Identifier: Apache-2.0
//
// Pipeline B: an end-to-end hand-gesture detector. Any detector network
// that the generic ONNX adapter runs (onnx_detector.h: centre grid, SSD,
// YOLO, classify+regress) whose class names are gesture names
// (shared/spec/gestures.md: "zero" ... "ok") finds the hands in the whole
// frame with their gestures; then the diver's two hands are picked and
// their sides named as for every recognizer (AssignSides,
// gesture_recognizer.h). Class names that are not gestures ("background",
// "diver", ...) are read and ignored.
//
// Optionally a crop classifier of the ten gestures (gesture_classifier.h:
// the 32x32 CNN) re-reads each detected hand at the frame's full
// resolution, where the detector saw it at its smaller input: the fingers
// that tell one, three, four and five apart are a few pixels wide there.
//
// Stateless across frames. One instance per session (it owns a cv::dnn
// network); not thread-safe. The loaded model is shared.

#ifndef DIVERLINK_PERCEPTION_DETECTOR_GESTURE_RECOGNIZER_H_
#define DIVERLINK_PERCEPTION_DETECTOR_GESTURE_RECOGNIZER_H_

#include <memory>
#include <optional>
#include <vector>

#include "absl/status/statusor.h"
#include "perception/gesture_classifier.h"
#include "perception/gesture_recognizer.h"
#include "perception/onnx_detector.h"

namespace diverlink::perception {

struct DetectorGestureOptions {
  // Two hands of one class must have centres this share of the image width
  // apart (gestures.md; the same rule as pipeline A's).
  float min_same_class_gap = kMinSameClassGap;
  // How the classifier, when there is one, reads each box: mirrored as well
  // by default, which decoded 287 of val's 320 instruction videos against
  // 282 as seen (docs/gestures.md).
  HandReading reading = HandReading::kWithMirror;
};

class DetectorGestureRecognizer : public GestureRecognizer {
 public:
  // INVALID_ARGUMENT, naming the model's source, when the model is a crop
  // classifier (OUTPUT_LAYOUT_CLASSIFIER: pipeline A's), has no class named
  // after a gesture, or its network cannot be built; or when `classifier`,
  // if given, is not a gesture classifier (GestureClassifier::Create).
  static absl::StatusOr<std::unique_ptr<DetectorGestureRecognizer>> Create(
      DetectorGestureOptions options,
      std::shared_ptr<const LoadedDetectorModel> model,
      std::shared_ptr<const LoadedDetectorModel> classifier = nullptr);

  // The detector's boxes above the description's score_threshold, after
  // its per-class suppression, go to AssignSides. With a classifier the
  // detector only finds hands: a box scores the sum of its gesture classes'
  // scores (OutputDecoding::any_class; a hand split between two look-alike
  // gestures is still a hand) and boxes are suppressed across classes; each
  // box's gesture is the classifier's, and its confidence the detector's
  // score times the classifier's probability (a confident reading of a
  // doubtful box does not outrank a real hand). `time` is unused.
  absl::StatusOr<std::vector<HandDetection>> Recognize(
      const cv::Mat& bgr, absl::Time time) override;
  void Reset() override {}

  const LoadedDetectorModel& model() const { return boxes_.model(); }
  // Null without a classifier.
  const LoadedDetectorModel* classifier_model() const {
    return classifier_ ? &classifier_->model() : nullptr;
  }

 private:
  DetectorGestureRecognizer(DetectorGestureOptions options,
                            OnnxBoxDetector boxes,
                            std::vector<std::optional<fsm::Gesture>> gestures,
                            std::unique_ptr<GestureClassifier> classifier);

  DetectorGestureOptions options_;
  OnnxBoxDetector boxes_;
  // The gesture of each class index (nullopt: not a gesture).
  std::vector<std::optional<fsm::Gesture>> gestures_;
  std::unique_ptr<GestureClassifier> classifier_;  // Null: none.
};

}  // namespace diverlink::perception

#endif  // DIVERLINK_PERCEPTION_DETECTOR_GESTURE_RECOGNIZER_H_
