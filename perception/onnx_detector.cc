// SPDX-License-Identifier: Apache-2.0

#include "perception/onnx_detector.h"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "common/textproto.h"
#include "opencv2/imgproc.hpp"

namespace diverlink::perception {
namespace {

// How many output tensors each layout reads.
size_t OutputsOf(OutputLayout layout) {
  return layout == OUTPUT_LAYOUT_YOLO ? 1 : 2;
}

std::optional<ObjectClass> ClassOf(const std::string& name) {
  if (name == "diver") return ObjectClass::kDiver;
  if (name == "robot") return ObjectClass::kRobot;
  return std::nullopt;
}

absl::StatusOr<cv::dnn::Net> BuildNet(const LoadedDetectorModel& model) {
  try {
    cv::dnn::Net net = cv::dnn::readNetFromONNX(
        reinterpret_cast<const char*>(model.onnx.data()), model.onnx.size());
    if (net.empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat(model.source, ": OpenCV built an empty network from ",
                       model.description.onnx_file()));
    }
    net.setPreferableBackend(cv::dnn::DNN_BACKEND_OPENCV);
    net.setPreferableTarget(cv::dnn::DNN_TARGET_CPU);
    return net;
  } catch (const cv::Exception& e) {
    return absl::InvalidArgumentError(
        absl::StrCat(model.source, ": OpenCV cannot read ",
                     model.description.onnx_file(), ": ", e.what()));
  }
}

std::vector<std::string> OutputNames(const DetectorModel& d,
                                     const cv::dnn::Net& net) {
  if (d.output_names_size() > 0)
    return {d.output_names().begin(), d.output_names().end()};
  return net.getUnconnectedOutLayersNames();
}

}  // namespace

absl::Status ValidateDetectorModel(const DetectorModel& m) {
  auto bad = [](absl::string_view field, auto... why) {
    return absl::InvalidArgumentError(absl::StrCat(field, ": ", why...));
  };
  if (m.onnx_file().empty()) return bad("onnx_file", "missing");
  if (m.input_width() <= 0 || m.input_width() > 4096)
    return bad("input_width", "must be 1-4096, not ", m.input_width());
  if (m.input_height() <= 0 || m.input_height() > 4096)
    return bad("input_height", "must be 1-4096, not ", m.input_height());
  if (m.channel_order() == CHANNEL_ORDER_UNSPECIFIED ||
      !ChannelOrder_IsValid(m.channel_order()))
    return bad("channel_order", "set CHANNEL_ORDER_RGB or CHANNEL_ORDER_BGR");
  if (m.mean_size() != 3)
    return bad("mean", "needs 3 values, has ", m.mean_size());
  if (m.scale_size() != 3)
    return bad("scale", "needs 3 values, has ", m.scale_size());
  for (float s : m.scale()) {
    if (!(s > 0)) return bad("scale", "values must be positive, not ", s);
  }
  if (m.class_names_size() == 0) return bad("class_names", "missing");
  if (std::none_of(m.class_names().begin(), m.class_names().end(),
                   [](const std::string& n) { return ClassOf(n); }))
    return bad("class_names", "none is \"diver\" or \"robot\"");
  if (m.layout() == OUTPUT_LAYOUT_UNSPECIFIED ||
      !OutputLayout_IsValid(m.layout()))
    return bad("layout", "missing or unknown");
  if (m.output_names_size() != 0 &&
      static_cast<size_t>(m.output_names_size()) != OutputsOf(m.layout()))
    return bad("output_names", OutputLayout_Name(m.layout()), " reads ",
               OutputsOf(m.layout()), " outputs, ", m.output_names_size(),
               " are named");
  if (!(m.score_threshold() >= 0 && m.score_threshold() <= 1))
    return bad("score_threshold", "must be in [0, 1], not ",
               m.score_threshold());
  if (!(m.nms_iou() >= 0 && m.nms_iou() <= 1))
    return bad("nms_iou", "must be in [0, 1], not ", m.nms_iou());
  return absl::OkStatus();
}

absl::StatusOr<std::shared_ptr<const LoadedDetectorModel>> LoadDetectorModel(
    const std::string& path) {
  std::string text;
  if (absl::Status s = ReadTextFile(path, text); !s.ok()) return s;
  DetectorModel description;
  if (absl::Status s = ParseTextProto(text, path, description); !s.ok())
    return s;
  if (absl::Status s = ValidateDetectorModel(description); !s.ok())
    return absl::InvalidArgumentError(absl::StrCat(path, ": ", s.message()));
  const std::filesystem::path onnx_path =
      std::filesystem::path(path).parent_path() / description.onnx_file();
  std::ifstream in(onnx_path, std::ios::binary);
  if (!in) {
    return absl::NotFoundError(
        absl::StrCat(path, ": onnx_file: cannot read ", onnx_path.string()));
  }
  std::vector<uchar> onnx(std::istreambuf_iterator<char>(in), {});
  return MakeDetectorModel(std::move(description), path, std::move(onnx));
}

absl::StatusOr<std::shared_ptr<const LoadedDetectorModel>> MakeDetectorModel(
    DetectorModel description, std::string source, std::vector<uchar> onnx) {
  if (absl::Status s = ValidateDetectorModel(description); !s.ok())
    return absl::InvalidArgumentError(absl::StrCat(source, ": ", s.message()));
  auto model = std::make_shared<LoadedDetectorModel>();
  model->description = std::move(description);
  model->source = std::move(source);
  model->onnx = std::move(onnx);
  absl::StatusOr<cv::dnn::Net> net = BuildNet(*model);
  if (!net.ok()) return net.status();
  const OutputLayout layout = model->description.layout();
  const std::vector<std::string> names = OutputNames(model->description, *net);
  if (names.size() != OutputsOf(layout)) {
    return absl::InvalidArgumentError(
        absl::StrCat(model->source, ": ", OutputLayout_Name(layout), " reads ",
                     OutputsOf(layout), " outputs, the network has ",
                     names.size(), " (", absl::StrJoin(names, ", "), ")"));
  }
  for (const std::string& name : names) {
    if (net->getLayerId(name) < 0) {
      return absl::InvalidArgumentError(absl::StrCat(
          model->source, ": output_names: the network has no output \"", name,
          "\""));
    }
  }
  return model;
}

absl::StatusOr<std::unique_ptr<OnnxDetector>> OnnxDetector::Create(
    std::shared_ptr<const LoadedDetectorModel> model) {
  absl::StatusOr<cv::dnn::Net> net = BuildNet(*model);
  if (!net.ok()) return net.status();
  return std::unique_ptr<OnnxDetector>(
      new OnnxDetector(std::move(model), std::move(*net)));
}

OnnxDetector::OnnxDetector(std::shared_ptr<const LoadedDetectorModel> model,
                           cv::dnn::Net net)
    : model_(std::move(model)), net_(std::move(net)) {
  const DetectorModel& d = model_->description;
  output_names_ = OutputNames(d, net_);
  decoding_.input = cv::Size(d.input_width(), d.input_height());
  for (const std::string& name : d.class_names())
    decoding_.classes.push_back(ClassOf(name));
  decoding_.score_threshold = d.score_threshold();
  decoding_.nms_iou = d.nms_iou();
  mean_ = cv::Scalar(d.mean(0), d.mean(1), d.mean(2));
  scale_ = cv::Scalar(d.scale(0), d.scale(1), d.scale(2));
}

absl::StatusOr<std::vector<cv::Mat>> OnnxDetector::Forward(const cv::Mat& bgr) {
  if (bgr.empty() || bgr.type() != CV_8UC3) {
    return absl::InvalidArgumentError(
        absl::StrCat(model_->description.name(), ": needs a BGR8 image"));
  }
  // The training preprocessing (training/train_diver.py): area resize, then
  // the channel order, then (value - mean) * scale per channel.
  cv::resize(bgr, resized_, decoding_.input, 0, 0, cv::INTER_AREA);
  if (model_->description.channel_order() == CHANNEL_ORDER_RGB)
    cv::cvtColor(resized_, resized_, cv::COLOR_BGR2RGB);
  resized_.convertTo(converted_, CV_32F);
  cv::subtract(converted_, mean_, converted_);
  cv::multiply(converted_, scale_, converted_);
  cv::dnn::blobFromImage(converted_, blob_);
  try {
    net_.setInput(blob_);
    net_.forward(outputs_, output_names_);
  } catch (const cv::Exception& e) {
    return absl::InternalError(absl::StrCat(model_->description.name(),
                                            ": inference failed: ", e.what()));
  }
  return outputs_;
}

absl::StatusOr<std::vector<Detection>> OnnxDetector::Detect(
    const cv::Mat& bgr, absl::Time /*time*/) {
  absl::StatusOr<std::vector<cv::Mat>> outputs = Forward(bgr);
  if (!outputs.ok()) return outputs.status();
  decoding_.image = bgr.size();
  absl::StatusOr<std::vector<Detection>> found;
  switch (model_->description.layout()) {
    case OUTPUT_LAYOUT_CLASSIFY_REGRESS:
      found = DecodeClassifyRegress(*outputs, decoding_);
      break;
    case OUTPUT_LAYOUT_CENTER_GRID:
      found = DecodeCenterGrid(*outputs, decoding_);
      break;
    case OUTPUT_LAYOUT_SSD:
      found = DecodeSsd(*outputs, decoding_);
      break;
    case OUTPUT_LAYOUT_YOLO:
      found = DecodeYolo(*outputs, decoding_);
      break;
    default:
      return absl::InternalError("unchecked layout");
  }
  if (!found.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat(model_->source, ": ", found.status().message()));
  }
  return found;
}

}  // namespace diverlink::perception
