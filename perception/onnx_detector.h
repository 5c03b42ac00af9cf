// SPDX-License-Identifier: Apache-2.0
//
// Object detectors run through OpenCV's DNN module from an ONNX file and a
// description of how to feed and read it (detector_model.proto): the
// shipped diver detectors (models/diver-compact, the paper's architecture)
// and a lab's own SSD- or YOLO-style model alike.
//
// A DetectorModel is loaded and checked once and shared (immutable); each
// OnnxDetector owns its own cv::dnn::Net built from the model's bytes
// (onnx_network.h), because a Net is not safe to run from two threads. The
// detector is stateless across frames. Crop classifiers
// (OUTPUT_LAYOUT_CLASSIFIER) load the same way and run in OnnxClassifier
// (onnx_classifier.h).

#ifndef DIVERLINK_PERCEPTION_ONNX_DETECTOR_H_
#define DIVERLINK_PERCEPTION_ONNX_DETECTOR_H_

#include <memory>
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

class OnnxDetector : public DiverDetector {
 public:
  // INVALID_ARGUMENT when the network cannot be built or the model is a
  // crop classifier (OUTPUT_LAYOUT_CLASSIFIER: use OnnxClassifier).
  static absl::StatusOr<std::unique_ptr<OnnxDetector>> Create(
      std::shared_ptr<const LoadedDetectorModel> model);

  absl::StatusOr<std::vector<Detection>> Detect(const cv::Mat& bgr,
                                                absl::Time time) override;
  void Reset() override {}
  bool needs_sequence() const override { return false; }

  // The raw output tensors for `bgr` (for the equivalence test with the
  // training framework and for tools).
  absl::StatusOr<std::vector<cv::Mat>> Forward(const cv::Mat& bgr);

  const LoadedDetectorModel& model() const { return network_.model(); }

 private:
  explicit OnnxDetector(OnnxNetwork network);

  OnnxNetwork network_;
  OutputDecoding decoding_;
};

}  // namespace diverlink::perception

#endif  // DIVERLINK_PERCEPTION_ONNX_DETECTOR_H_
