// SPDX-License-Identifier: Apache-2.0

#include "perception/onnx_detector.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "common/textproto.h"

namespace diverlink::perception {
namespace {

// How many output tensors each layout reads.
size_t OutputsOf(OutputLayout layout) {
  if (layout == OUTPUT_LAYOUT_YOLO || layout == OUTPUT_LAYOUT_CLASSIFIER)
    return 1;
  return 2;
}

std::optional<ObjectClass> ClassOf(const std::string& name) {
  if (name == "diver") return ObjectClass::kDiver;
  if (name == "robot") return ObjectClass::kRobot;
  return std::nullopt;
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
  for (float v : m.mean()) {
    if (!std::isfinite(v)) return bad("mean", "values must be finite, not ", v);
  }
  for (float s : m.scale()) {
    if (!(s > 0) || !std::isfinite(s))
      return bad("scale", "values must be positive and finite, not ", s);
  }
  if (m.class_names_size() == 0) return bad("class_names", "missing");
  if (m.layout() == OUTPUT_LAYOUT_UNSPECIFIED ||
      !OutputLayout_IsValid(m.layout()))
    return bad("layout", "missing or unknown");
  const bool classifier = m.layout() == OUTPUT_LAYOUT_CLASSIFIER;
  if (classifier && !(m.crop_scale() > 0 && std::isfinite(m.crop_scale())))
    return bad("crop_scale", "a classifier needs a positive crop_scale, not ",
               m.crop_scale());
  if (!classifier && m.crop_scale() != 0)
    return bad("crop_scale", "only a classifier (OUTPUT_LAYOUT_CLASSIFIER) ",
               "crops; a detector's must be 0, not ", m.crop_scale());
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
  absl::StatusOr<OnnxNetwork> net = OnnxNetwork::Create(model);
  if (!net.ok()) return net.status();
  const DetectorModel& d = model->description;
  const OutputLayout layout = d.layout();
  const std::vector<std::string>& names = net->output_names();
  if (names.size() != OutputsOf(layout)) {
    return absl::InvalidArgumentError(
        absl::StrCat(model->source, ": ", OutputLayout_Name(layout), " reads ",
                     OutputsOf(layout), " outputs, the network has ",
                     names.size(), " (", absl::StrJoin(names, ", "), ")"));
  }
  if (layout == OUTPUT_LAYOUT_CLASSIFIER) {
    // A classifier's output size does not depend on the image: check it on
    // the grey image Create ran rather than at the first hand.
    const cv::Mat& out = net->outputs()[0];
    if (out.total() != static_cast<size_t>(d.class_names_size())) {
      return absl::InvalidArgumentError(
          absl::StrCat(model->source, ": class_names: ", d.class_names_size(),
                       " names, the network's output \"", names[0], "\" has ",
                       out.total(), " values"));
    }
  }
  return model;
}

absl::StatusOr<OnnxBoxDetector> OnnxBoxDetector::Create(
    std::shared_ptr<const LoadedDetectorModel> model,
    std::vector<bool> reported, bool any_class) {
  if (model->description.layout() == OUTPUT_LAYOUT_CLASSIFIER) {
    return absl::InvalidArgumentError(absl::StrCat(
        model->source,
        ": is a crop classifier (OUTPUT_LAYOUT_CLASSIFIER), not a detector; "
        "run it with OnnxClassifier"));
  }
  if (reported.size() !=
      static_cast<size_t>(model->description.class_names_size())) {
    return absl::InvalidArgumentError(absl::StrCat(
        model->source, ": ", reported.size(), " classes to report for ",
        model->description.class_names_size(), " class_names"));
  }
  absl::StatusOr<OnnxNetwork> network = OnnxNetwork::Create(std::move(model));
  if (!network.ok()) return network.status();
  return OnnxBoxDetector(*std::move(network), std::move(reported), any_class);
}

OnnxBoxDetector::OnnxBoxDetector(OnnxNetwork network,
                                 std::vector<bool> reported, bool any_class)
    : network_(std::move(network)) {
  const DetectorModel& d = network_.model().description;
  decoding_.input = cv::Size(d.input_width(), d.input_height());
  decoding_.reported = std::move(reported);
  decoding_.score_threshold = d.score_threshold();
  decoding_.nms_iou = d.nms_iou();
  decoding_.any_class = any_class;
}

absl::StatusOr<std::vector<cv::Mat>> OnnxBoxDetector::Forward(
    const cv::Mat& bgr) {
  if (absl::Status s = network_.Forward(bgr); !s.ok()) return s;
  return network_.outputs();
}

absl::StatusOr<std::vector<ClassDetection>> OnnxBoxDetector::Detect(
    const cv::Mat& bgr) {
  if (absl::Status s = network_.Forward(bgr); !s.ok()) return s;
  decoding_.image = bgr.size();
  absl::StatusOr<std::vector<ClassDetection>> found = DecodeOutputs(
      model().description.layout(), network_.outputs(), decoding_);
  if (!found.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat(model().source, ": ", found.status().message()));
  }
  return found;
}

absl::StatusOr<std::unique_ptr<OnnxDetector>> OnnxDetector::Create(
    std::shared_ptr<const LoadedDetectorModel> model) {
  std::vector<std::optional<ObjectClass>> classes;
  std::vector<bool> reported;
  for (const std::string& name : model->description.class_names()) {
    classes.push_back(ClassOf(name));
    reported.push_back(classes.back().has_value());
  }
  if (model->description.layout() != OUTPUT_LAYOUT_CLASSIFIER &&
      std::find(reported.begin(), reported.end(), true) == reported.end()) {
    return absl::InvalidArgumentError(absl::StrCat(
        model->source, ": class_names: none is \"diver\" or \"robot\""));
  }
  absl::StatusOr<OnnxBoxDetector> boxes =
      OnnxBoxDetector::Create(std::move(model), std::move(reported));
  if (!boxes.ok()) return boxes.status();
  return std::unique_ptr<OnnxDetector>(
      new OnnxDetector(*std::move(boxes), std::move(classes)));
}

OnnxDetector::OnnxDetector(OnnxBoxDetector boxes,
                           std::vector<std::optional<ObjectClass>> classes)
    : boxes_(std::move(boxes)), classes_(std::move(classes)) {}

absl::StatusOr<std::vector<Detection>> OnnxDetector::Detect(
    const cv::Mat& bgr, absl::Time /*time*/) {
  absl::StatusOr<std::vector<ClassDetection>> found = boxes_.Detect(bgr);
  if (!found.ok()) return found.status();
  std::vector<Detection> detections;
  detections.reserve(found->size());
  for (const ClassDetection& d : *found) {
    detections.push_back({d.box, *classes_[d.class_index], d.confidence});
  }
  return detections;
}

}  // namespace diverlink::perception
