// SPDX-License-Identifier: Apache-2.0
//
// What OnnxDetector (onnx_detector.h) and OnnxClassifier
// (onnx_classifier.h) share: a loaded model (its checked description and
// ONNX bytes) and one cv::dnn network of it, fed exactly as the description
// says (area resize to the input size, channel order, (value - mean) *
// scale per channel, one NCHW float image) and read by its output names.
//
// A LoadedDetectorModel is immutable and may be shared by any number of
// threads. An OnnxNetwork is not safe to use from two threads at once (a
// cv::dnn::Net is not); it reuses its buffers, so a frame costs no
// allocation once sizes settle.

#ifndef DIVERLINK_PERCEPTION_ONNX_NETWORK_H_
#define DIVERLINK_PERCEPTION_ONNX_NETWORK_H_

#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "opencv2/core.hpp"
#include "opencv2/dnn.hpp"
#include "perception/detector_model.pb.h"

namespace diverlink::perception {

// A checked model description and the ONNX bytes it names.
struct LoadedDetectorModel {
  DetectorModel description;
  std::string source;  // The description's path, for messages.
  std::vector<uchar> onnx;
};

class OnnxNetwork {
 public:
  // Builds OpenCV's network from the model's bytes (OpenCV's own CPU
  // backend) and runs it once on a grey image of its input size, so that
  // the first real image pays no set-up; outputs() holds that run's.
  // INVALID_ARGUMENT naming the model's source when OpenCV cannot read the
  // bytes, the network lacks an output the description names, or it cannot
  // run.
  static absl::StatusOr<OnnxNetwork> Create(
      std::shared_ptr<const LoadedDetectorModel> model);

  OnnxNetwork(OnnxNetwork&&) = default;
  OnnxNetwork& operator=(OnnxNetwork&&) = default;
  OnnxNetwork(const OnnxNetwork&) = delete;  // Two copies would share a Net.
  OnnxNetwork& operator=(const OnnxNetwork&) = delete;

  // Runs the network on `bgr` (BGR8, any size) after the description's
  // preprocessing. On success outputs() holds the named outputs in order,
  // until the next call. INVALID_ARGUMENT for an empty or non-BGR8 image,
  // INTERNAL when OpenCV fails (both name the model).
  absl::Status Forward(const cv::Mat& bgr);
  const std::vector<cv::Mat>& outputs() const { return outputs_; }

  // The outputs read: the description's output_names, or when it names
  // none the network's own unconnected outputs, in their order.
  const std::vector<std::string>& output_names() const { return output_names_; }
  // Whether the network has a layer (an output) of this name.
  bool HasLayer(const std::string& name) const;

  const LoadedDetectorModel& model() const { return *model_; }
  const std::shared_ptr<const LoadedDetectorModel>& shared_model() const {
    return model_;
  }

 private:
  OnnxNetwork(std::shared_ptr<const LoadedDetectorModel> model,
              cv::dnn::Net net);

  std::shared_ptr<const LoadedDetectorModel> model_;
  cv::dnn::Net net_;
  std::vector<std::string> output_names_;
  cv::Size input_size_;
  cv::Scalar mean_, scale_;
  // Reused buffers.
  cv::Mat resized_, blob_;
  std::vector<cv::Mat> outputs_;
};

}  // namespace diverlink::perception

#endif  // DIVERLINK_PERCEPTION_ONNX_NETWORK_H_
