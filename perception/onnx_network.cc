// SPDX-License-Identifier: Apache-2.0

#include "perception/onnx_network.h"

#include <utility>

#include "absl/strings/str_cat.h"
#include "opencv2/imgproc.hpp"

namespace diverlink::perception {

absl::StatusOr<OnnxNetwork> OnnxNetwork::Create(
    std::shared_ptr<const LoadedDetectorModel> model) {
  try {
    cv::dnn::Net net = cv::dnn::readNetFromONNX(
        reinterpret_cast<const char*>(model->onnx.data()), model->onnx.size());
    if (net.empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat(model->source, ": OpenCV built an empty network from ",
                       model->description.onnx_file()));
    }
    net.setPreferableBackend(cv::dnn::DNN_BACKEND_OPENCV);
    net.setPreferableTarget(cv::dnn::DNN_TARGET_CPU);
    OnnxNetwork network(model, std::move(net));
    for (const std::string& name : network.output_names()) {
      if (!network.HasLayer(name)) {
        return absl::InvalidArgumentError(absl::StrCat(
            model->source, ": output_names: the network has no output \"", name,
            "\""));
      }
    }
    // OpenCV sets a network up (allocates and fuses its layers) on its first
    // pass. Doing that here, on a grey image, spares a stream's first frame
    // the wait, and refuses a network that cannot run at its input size.
    const DetectorModel& d = model->description;
    const cv::Mat grey(d.input_height(), d.input_width(), CV_8UC3,
                       cv::Scalar::all(128));
    if (absl::Status s = network.Forward(grey); !s.ok()) {
      return absl::InvalidArgumentError(
          absl::StrCat(model->source, ": ", s.message()));
    }
    return network;
  } catch (const cv::Exception& e) {
    return absl::InvalidArgumentError(
        absl::StrCat(model->source, ": OpenCV cannot read ",
                     model->description.onnx_file(), ": ", e.what()));
  }
}

OnnxNetwork::OnnxNetwork(std::shared_ptr<const LoadedDetectorModel> model,
                         cv::dnn::Net net)
    : model_(std::move(model)), net_(std::move(net)) {
  const DetectorModel& d = model_->description;
  if (d.output_names_size() > 0) {
    output_names_.assign(d.output_names().begin(), d.output_names().end());
  } else {
    output_names_ = net_.getUnconnectedOutLayersNames();
  }
  input_size_ = cv::Size(d.input_width(), d.input_height());
  mean_ = cv::Scalar(d.mean(0), d.mean(1), d.mean(2));
  scale_ = cv::Scalar(d.scale(0), d.scale(1), d.scale(2));
}

bool OnnxNetwork::HasLayer(const std::string& name) const {
  return net_.getLayerId(name) >= 0;
}

absl::Status OnnxNetwork::Forward(const cv::Mat& bgr) {
  if (bgr.empty() || bgr.type() != CV_8UC3) {
    return absl::InvalidArgumentError(
        absl::StrCat(model_->description.name(), ": needs a BGR8 image"));
  }
  // The training preprocessing (training/train_diver.py, train_gesture.py):
  // area resize, then the channel order, then (value - mean) * scale, into
  // one NCHW float image in a single pass.
  cv::resize(bgr, resized_, input_size_, 0, 0, cv::INTER_AREA);
  const bool rgb = model_->description.channel_order() == CHANNEL_ORDER_RGB;
  const int plane = input_size_.area();
  blob_.create({1, 3, input_size_.height, input_size_.width}, CV_32F);
  for (int c = 0; c < 3; ++c) {
    const int from = rgb ? 2 - c : c;  // The decoded image is BGR.
    const float mean = static_cast<float>(mean_[c]);
    const float scale = static_cast<float>(scale_[c]);
    float* out = blob_.ptr<float>() + static_cast<ptrdiff_t>(c) * plane;
    for (int y = 0; y < input_size_.height; ++y) {
      const uchar* in = resized_.ptr<uchar>(y) + from;
      for (int x = 0; x < input_size_.width; ++x) {
        *out++ = (static_cast<float>(in[3 * x]) - mean) * scale;
      }
    }
  }
  try {
    net_.setInput(blob_);
    net_.forward(outputs_, output_names_);
  } catch (const cv::Exception& e) {
    return absl::InternalError(absl::StrCat(model_->description.name(),
                                            ": inference failed: ", e.what()));
  }
  return absl::OkStatus();
}

}  // namespace diverlink::perception
