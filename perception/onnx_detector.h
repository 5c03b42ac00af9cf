// SPDX-License-Identifier: Apache-2.0
//
// Object detectors run through OpenCV's DNN module from an ONNX file and a
// description of how to feed and read it (detector_model.proto): the
// shipped diver detectors (models/diver-compact, the paper's architecture)
// and a lab's own SSD- or YOLO-style model alike.
//
// A DetectorModel is loaded and checked once and shared (immutable); each
// OnnxBoxDetector (and the OnnxDetector of divers and robots over one)
// owns its own cv::dnn::Net built from the model's bytes (onnx_network.h),
// because a Net is not safe to run from two threads. The detectors are
// stateless across frames. Crop classifiers
// (OUTPUT_LAYOUT_CLASSIFIER) load the same way and run in OnnxClassifier
// (onnx_classifier.h).

#ifndef DIVERLINK_PERCEPTION_ONNX_DETECTOR_H_
#define DIVERLINK_PERCEPTION_ONNX_DETECTOR_H_

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "perception/detector_model.pb.h"
#include "perception/detector_outputs.h"
#include "perception/diver_detector.h"
#include "perception/onnx_network.h"

namespace diverlink::perception {

// Reads the description at `path` (protobuf text) and the ONNX file beside
// it, checks every field and that OpenCV can build the network with the
// named outputs (for a classifier also that its output holds one value per
// class). Errors name the file and the field.
absl::StatusOr<std::shared_ptr<const LoadedDetectorModel>> LoadDetectorModel(
    const std::string& path);

// A model from a parsed description and the network's bytes (e.g. a model
// compiled into the binary), with LoadDetectorModel's checks; `source`
// names it in messages.
absl::StatusOr<std::shared_ptr<const LoadedDetectorModel>> MakeDetectorModel(
    DetectorModel description, std::string source, std::vector<uchar> onnx);

// INVALID_ARGUMENT naming the first bad field of a description.
absl::Status ValidateDetectorModel(const DetectorModel& model);

// Any detector network's boxes by class index: the frame fed as the
// description says, the outputs decoded by its layout (detector_outputs.h),
// thresholded and suppressed per class. What the classes are is the
// caller's: OnnxDetector reports divers and robots, DetectorGestureRecognizer
// (detector_gesture_recognizer.h) hands. Not thread-safe.
class OnnxBoxDetector {
 public:
  // `reported` has one entry per class name: whether boxes of that class
  // are returned (the others, e.g. "background", are read and ignored).
  // With `any_class` the caller names the classes itself, and objects are
  // found by their reported classes' summed score (OutputDecoding).
  // INVALID_ARGUMENT, naming the model's source, when `reported` has the
  // wrong size, the model is a crop classifier (OUTPUT_LAYOUT_CLASSIFIER:
  // use OnnxClassifier) or the network cannot be built.
  static absl::StatusOr<OnnxBoxDetector> Create(
      std::shared_ptr<const LoadedDetectorModel> model,
      std::vector<bool> reported, bool any_class = false);

  // The reported classes' boxes in one BGR8 frame, most confident first.
  absl::StatusOr<std::vector<ClassDetection>> Detect(const cv::Mat& bgr);

  // The raw output tensors for `bgr` (for the equivalence test with the
  // training framework and for tools).
  absl::StatusOr<std::vector<cv::Mat>> Forward(const cv::Mat& bgr);

  const LoadedDetectorModel& model() const { return network_.model(); }

 private:
  OnnxBoxDetector(OnnxNetwork network, std::vector<bool> reported,
                  bool any_class);

  OnnxNetwork network_;
  OutputDecoding decoding_;
};

// The diver detector over an OnnxBoxDetector: the classes named "diver"
// and "robot" are reported, every other class is ignored.
class OnnxDetector : public DiverDetector {
 public:
  // INVALID_ARGUMENT when no class is named "diver" or "robot", the network
  // cannot be built or the model is a crop classifier (OUTPUT_LAYOUT_
  // CLASSIFIER: use OnnxClassifier); messages name the model's source.
  static absl::StatusOr<std::unique_ptr<OnnxDetector>> Create(
      std::shared_ptr<const LoadedDetectorModel> model);

  absl::StatusOr<std::vector<Detection>> Detect(const cv::Mat& bgr,
                                                absl::Time time) override;
  void Reset() override {}
  bool needs_sequence() const override { return false; }

  // The raw output tensors for `bgr` (OnnxBoxDetector::Forward).
  absl::StatusOr<std::vector<cv::Mat>> Forward(const cv::Mat& bgr) {
    return boxes_.Forward(bgr);
  }

  const LoadedDetectorModel& model() const { return boxes_.model(); }

 private:
  OnnxDetector(OnnxBoxDetector boxes,
               std::vector<std::optional<ObjectClass>> classes);

  OnnxBoxDetector boxes_;
  // What each class index reports (nullopt: not a diver or robot).
  std::vector<std::optional<ObjectClass>> classes_;
};

}  // namespace diverlink::perception

#endif  // DIVERLINK_PERCEPTION_ONNX_DETECTOR_H_
