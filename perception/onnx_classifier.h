// SPDX-License-Identifier: Apache-2.0
//
// Crop classifiers run through OpenCV's DNN module: the class probabilities
// of one object in a frame, e.g. which of the ten gestures
// (../shared/spec/gestures.md) a hand shows, with the paper's 32x32 CNN
// (models/gesture-cnn, built in as kDefaultGestureModel). The model is a
// description with layout OUTPUT_LAYOUT_CLASSIFIER (detector_model.proto),
// loaded like a detector's (LoadDetectorModel, LoadBuiltinDetectorModel).
//
// Per object: the square of side crop_scale x the box's longest side around
// the box's centre (CropSquare), then exactly the description's
// preprocessing (onnx_network.h), the network, its [1, n] probabilities.
//
// Each OnnxClassifier owns its own network and buffers: not safe to use
// from two threads at once (make one per thread or session); it allocates
// nothing per call once the sizes settle.

#ifndef DIVERLINK_PERCEPTION_ONNX_CLASSIFIER_H_
#define DIVERLINK_PERCEPTION_ONNX_CLASSIFIER_H_

#include <memory>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "opencv2/core.hpp"
#include "perception/onnx_network.h"

namespace diverlink::perception {

// The crop rule every classifier of crops uses (and
// training/train_gesture.py's crop_square): the square of side
// max(1, floor(crop_scale * max(box.width, box.height) + 0.5)) pixels whose
// top-left corner is floor(centre - side / 2 + 0.5) in each axis, the
// centre being the box's; pixels outside `image` repeat its nearest border
// pixel (cv::BORDER_REPLICATE). `crop` gets a copy (its buffer is reused).
// INVALID_ARGUMENT, `crop` unchanged, for an empty image, a box without
// area or with non-finite values, a crop_scale that is not positive, or a
// square that misses the image entirely.
absl::Status CropSquare(const cv::Mat& image, const cv::Rect2f& box,
                        float crop_scale, cv::Mat& crop);

// Which way round a crop goes to the network.
enum class CropView {
  kAsSeen,
  kMirrored,  // Flipped left to right.
};

class OnnxClassifier {
 public:
  // INVALID_ARGUMENT when the model is not a crop classifier (a detector's
  // description: use OnnxDetector) or OpenCV cannot build its network.
  static absl::StatusOr<std::unique_ptr<OnnxClassifier>> Create(
      std::shared_ptr<const LoadedDetectorModel> model);

  OnnxClassifier(const OnnxClassifier&) = delete;
  OnnxClassifier& operator=(const OnnxClassifier&) = delete;

  // The probabilities of the model's classes (class_names order, summing
  // to 1 for a soft-max output) for the object in `box` (pixels of `bgr`,
  // a BGR8 frame), its crop seen as `view` says. INVALID_ARGUMENT for a
  // bad image or box (CropSquare's cases), INTERNAL when inference fails;
  // on error `probabilities` is unchanged.
  absl::Status Classify(const cv::Mat& bgr, const cv::Rect2f& box,
                        std::vector<float>& probabilities,
                        CropView view = CropView::kAsSeen);

  const LoadedDetectorModel& model() const { return network_.model(); }

 private:
  explicit OnnxClassifier(OnnxNetwork network);

  OnnxNetwork network_;
  float crop_scale_;
  cv::Mat crop_;  // Reused.
};

}  // namespace diverlink::perception

#endif  // DIVERLINK_PERCEPTION_ONNX_CLASSIFIER_H_
