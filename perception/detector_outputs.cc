// SPDX-License-Identifier: Apache-2.0

#include "perception/detector_outputs.h"

#include <algorithm>
#include <cmath>
#include <optional>
#include <string>

#include "absl/strings/str_cat.h"

namespace diverlink::perception {
namespace {

float Sigmoid(float x) { return 1.0f / (1.0f + std::exp(-x)); }

// The blob's shape as "[1, 3, 16, 20]" for error messages.
std::string ShapeOf(const cv::Mat& m) {
  std::string s = "[";
  for (int i = 0; i < m.dims; ++i)
    absl::StrAppend(&s, i ? ", " : "", m.size[i]);
  return s + "]";
}

absl::Status CheckOutputCount(const std::vector<cv::Mat>& outputs, size_t n,
                              const char* layout) {
  if (outputs.size() != n) {
    return absl::InvalidArgumentError(absl::StrCat(
        layout, " needs ", n, " outputs, the network gave ", outputs.size()));
  }
  for (const cv::Mat& m : outputs) {
    if (m.type() != CV_32F) {
      return absl::InvalidArgumentError(
          absl::StrCat(layout, ": outputs must be float32"));
    }
  }
  return absl::OkStatus();
}

// Whether a detection of `confidence` is kept: never a NaN (a network's
// overflow), which every `<` comparison would let through.
bool AboveThreshold(float confidence, float threshold) {
  return confidence >= threshold;
}

// A box in input pixels, scaled to the image and clipped to it; nullopt
// when nothing of it is inside, or a corner is not a number (std::clamp
// passes NaN through).
std::optional<cv::Rect2f> ToImage(float x0, float y0, float x1, float y1,
                                  const OutputDecoding& d) {
  if (!std::isfinite(x0) || !std::isfinite(y0) || !std::isfinite(x1) ||
      !std::isfinite(y1)) {
    return std::nullopt;
  }
  const float sx = static_cast<float>(d.image.width) / d.input.width;
  const float sy = static_cast<float>(d.image.height) / d.input.height;
  x0 = std::clamp(x0 * sx, 0.0f, static_cast<float>(d.image.width));
  x1 = std::clamp(x1 * sx, 0.0f, static_cast<float>(d.image.width));
  y0 = std::clamp(y0 * sy, 0.0f, static_cast<float>(d.image.height));
  y1 = std::clamp(y1 * sy, 0.0f, static_cast<float>(d.image.height));
  if (x1 <= x0 || y1 <= y0) return std::nullopt;
  return cv::Rect2f(x0, y0, x1 - x0, y1 - y0);
}

// The reported class with the highest of `scores` (one per class), or -1
// when none is reported.
int BestReported(const float* scores, const std::vector<bool>& reported) {
  int best = -1;
  for (int k = 0; k < static_cast<int>(reported.size()); ++k) {
    if (reported[k] && (best < 0 || scores[k] > scores[best])) best = k;
  }
  return best;
}

// The sum of the reported classes' `scores`, at most 1 (any_class).
float AnyReported(const float* scores, const std::vector<bool>& reported) {
  float sum = 0;
  for (int k = 0; k < static_cast<int>(reported.size()); ++k) {
    if (reported[k]) sum += scores[k];
  }
  return std::min(sum, 1.0f);
}

// Whether `map[row, col]` is at least each of its 3x3 neighbours.
bool IsPeak(const float* map, int rows, int cols, int row, int col) {
  const float v = map[row * cols + col];
  for (int dr = -1; dr <= 1; ++dr) {
    for (int dc = -1; dc <= 1; ++dc) {
      const int r = row + dr, q = col + dc;
      if ((dr || dc) && r >= 0 && r < rows && q >= 0 && q < cols &&
          map[r * cols + q] > v) {
        return false;
      }
    }
  }
  return true;
}

}  // namespace

float Iou(const cv::Rect2f& a, const cv::Rect2f& b) {
  const float inter = (a & b).area();
  const float uni = a.area() + b.area() - inter;
  return uni > 0 ? inter / uni : 0.0f;
}

std::vector<ClassDetection> SuppressOverlaps(
    std::vector<ClassDetection> detections, float nms_iou,
    bool across_classes) {
  std::sort(detections.begin(), detections.end(),
            [](const ClassDetection& a, const ClassDetection& b) {
              return a.confidence > b.confidence;
            });
  std::vector<ClassDetection> kept;
  for (const ClassDetection& d : detections) {
    const bool overlaps =
        std::any_of(kept.begin(), kept.end(), [&](const ClassDetection& k) {
          return (across_classes || k.class_index == d.class_index) &&
                 (nms_iou <= 0 || Iou(k.box, d.box) > nms_iou);
        });
    if (!overlaps) kept.push_back(d);
  }
  return kept;
}

absl::StatusOr<std::vector<ClassDetection>> DecodeClassifyRegress(
    const std::vector<cv::Mat>& outputs, const OutputDecoding& decoding) {
  if (absl::Status s = CheckOutputCount(outputs, 2, "CLASSIFY_REGRESS");
      !s.ok())
    return s;
  const int n = static_cast<int>(decoding.reported.size());
  if (outputs[0].total() != static_cast<size_t>(n) ||
      outputs[1].total() != static_cast<size_t>(4 * n)) {
    return absl::InvalidArgumentError(
        absl::StrCat("CLASSIFY_REGRESS with ", n, " classes wants outputs [1, ",
                     n, "] and [1, ", 4 * n, "], the network gave ",
                     ShapeOf(outputs[0]), " and ", ShapeOf(outputs[1])));
  }
  const float* logits = outputs[0].ptr<float>();
  const float* boxes = outputs[1].ptr<float>();
  // Soft-max over all classes, background included.
  const float top = *std::max_element(logits, logits + n);
  float sum = 0;
  for (int k = 0; k < n; ++k) sum += std::exp(logits[k] - top);
  int best = static_cast<int>(std::max_element(logits, logits + n) - logits);
  float confidence = 1.0f / sum;  // exp(top - top) / sum.
  std::vector<ClassDetection> found;
  if (decoding.any_class) {
    std::vector<float> p(n);
    for (int k = 0; k < n; ++k) p[k] = std::exp(logits[k] - top) / sum;
    best = BestReported(p.data(), decoding.reported);
    if (best < 0) return found;
    confidence = AnyReported(p.data(), decoding.reported);
  }
  if (!decoding.reported[best] ||
      !AboveThreshold(confidence, decoding.score_threshold))
    return found;
  const float* b = boxes + 4 * best;
  const float w = static_cast<float>(decoding.input.width);
  const float h = static_cast<float>(decoding.input.height);
  if (std::optional<cv::Rect2f> box =
          ToImage(b[0] * w, b[1] * h, b[2] * w, b[3] * h, decoding)) {
    found.push_back({*box, best, confidence});
  }
  return found;
}

absl::StatusOr<std::vector<ClassDetection>> DecodeCenterGrid(
    const std::vector<cv::Mat>& outputs, const OutputDecoding& decoding) {
  if (absl::Status s = CheckOutputCount(outputs, 2, "CENTER_GRID"); !s.ok())
    return s;
  const cv::Mat& centres = outputs[0];
  const cv::Mat& boxes = outputs[1];
  const int n = static_cast<int>(decoding.reported.size());
  if (centres.dims != 4 || boxes.dims != 4 || centres.size[0] != 1 ||
      centres.size[1] != n || boxes.size[1] != 4 ||
      boxes.size[2] != centres.size[2] || boxes.size[3] != centres.size[3]) {
    return absl::InvalidArgumentError(
        absl::StrCat("CENTER_GRID with ", n, " classes wants outputs [1, ", n,
                     ", H, W] and [1, 4, H, W], the network gave ",
                     ShapeOf(centres), " and ", ShapeOf(boxes)));
  }
  const int gh = centres.size[2], gw = centres.size[3];
  const float stride_x = static_cast<float>(decoding.input.width) / gw;
  const float stride_y = static_cast<float>(decoding.input.height) / gh;
  const float t = decoding.score_threshold;
  const float* box = boxes.ptr<float>();
  const int plane = gh * gw;
  std::vector<ClassDetection> found;
  auto add = [&](int cell, int class_index, float confidence) {
    const int row = cell / gw, col = cell % gw;
    const float cx = (col + Sigmoid(box[cell])) * stride_x;
    const float cy = (row + Sigmoid(box[plane + cell])) * stride_y;
    const float w = std::exp(std::min(box[2 * plane + cell], 20.0f));
    const float h = std::exp(std::min(box[3 * plane + cell], 20.0f));
    if (std::optional<cv::Rect2f> r =
            ToImage(cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2, decoding)) {
      found.push_back({*r, class_index, confidence});
    }
  };
  if (decoding.any_class) {
    // Per cell the classes' scores side by side, then the cell's sum.
    std::vector<float> scores(static_cast<size_t>(n)), any(plane);
    std::vector<int> best(plane);
    for (int i = 0; i < plane; ++i) {
      for (int k = 0; k < n; ++k) {
        scores[k] = Sigmoid(centres.ptr<float>()[k * plane + i]);
      }
      best[i] = BestReported(scores.data(), decoding.reported);
      any[i] = best[i] < 0 ? 0 : AnyReported(scores.data(), decoding.reported);
    }
    for (int i = 0; i < plane; ++i) {
      if (best[i] >= 0 && any[i] >= t &&
          IsPeak(any.data(), gh, gw, i / gw, i % gw)) {
        add(i, best[i], any[i]);
      }
    }
    return SuppressOverlaps(std::move(found), decoding.nms_iou, true);
  }
  // Thresholding the logit avoids a sigmoid per cell.
  const float logit_threshold = t <= 0   ? -INFINITY
                                : t >= 1 ? INFINITY
                                         : std::log(t / (1 - t));
  for (int k = 0; k < n; ++k) {
    if (!decoding.reported[k]) continue;
    const float* c = centres.ptr<float>() + k * plane;
    for (int i = 0; i < plane; ++i) {
      if (c[i] >= logit_threshold && IsPeak(c, gh, gw, i / gw, i % gw)) {
        add(i, k, Sigmoid(c[i]));
      }
    }
  }
  return SuppressOverlaps(std::move(found), decoding.nms_iou);
}

absl::StatusOr<std::vector<ClassDetection>> DecodeSsd(
    const std::vector<cv::Mat>& outputs, const OutputDecoding& decoding) {
  if (absl::Status s = CheckOutputCount(outputs, 2, "SSD"); !s.ok()) return s;
  const cv::Mat& boxes = outputs[0];
  const cv::Mat& scores = outputs[1];
  const int n = static_cast<int>(decoding.reported.size());
  if (boxes.dims != 3 || scores.dims != 3 || boxes.size[2] != 4 ||
      scores.size[2] != n || boxes.size[1] != scores.size[1]) {
    return absl::InvalidArgumentError(absl::StrCat(
        "SSD with ", n, " classes wants outputs [1, N, 4] and [1, N, ", n,
        "], the network gave ", ShapeOf(boxes), " and ", ShapeOf(scores)));
  }
  const float w = static_cast<float>(decoding.input.width);
  const float h = static_cast<float>(decoding.input.height);
  std::vector<ClassDetection> found;
  for (int i = 0; i < boxes.size[1]; ++i) {
    const float* b = boxes.ptr<float>() + 4 * i;
    const float* p = scores.ptr<float>() + n * i;
    auto add = [&](int k, float confidence) {
      if (!AboveThreshold(confidence, decoding.score_threshold)) return;
      if (std::optional<cv::Rect2f> r =
              ToImage(b[0] * w, b[1] * h, b[2] * w, b[3] * h, decoding)) {
        found.push_back({*r, k, confidence});
      }
    };
    if (decoding.any_class) {
      const int best = BestReported(p, decoding.reported);
      if (best >= 0) add(best, AnyReported(p, decoding.reported));
      continue;
    }
    for (int k = 0; k < n; ++k) {
      if (decoding.reported[k]) add(k, p[k]);
    }
  }
  return SuppressOverlaps(std::move(found), decoding.nms_iou,
                          decoding.any_class);
}

absl::StatusOr<std::vector<ClassDetection>> DecodeYolo(
    const std::vector<cv::Mat>& outputs, const OutputDecoding& decoding) {
  if (absl::Status s = CheckOutputCount(outputs, 1, "YOLO"); !s.ok()) return s;
  const cv::Mat& rows = outputs[0];
  const int n = static_cast<int>(decoding.reported.size());
  if (rows.dims != 3 || rows.size[2] != 5 + n) {
    return absl::InvalidArgumentError(
        absl::StrCat("YOLO with ", n, " classes wants output [1, N, ", 5 + n,
                     "], the network gave ", ShapeOf(rows)));
  }
  std::vector<ClassDetection> found;
  for (int i = 0; i < rows.size[1]; ++i) {
    const float* r = rows.ptr<float>() + (5 + n) * i;
    const float* p = r + 5;
    const int k = decoding.any_class
                      ? BestReported(p, decoding.reported)
                      : static_cast<int>(std::max_element(p, p + n) - p);
    if (k < 0 || !decoding.reported[k]) continue;
    const float score =
        r[4] * (decoding.any_class ? AnyReported(p, decoding.reported) : p[k]);
    if (!AboveThreshold(score, decoding.score_threshold)) continue;
    if (std::optional<cv::Rect2f> box =
            ToImage(r[0] - r[2] / 2, r[1] - r[3] / 2, r[0] + r[2] / 2,
                    r[1] + r[3] / 2, decoding)) {
      found.push_back({*box, k, score});
    }
  }
  return SuppressOverlaps(std::move(found), decoding.nms_iou,
                          decoding.any_class);
}

absl::StatusOr<std::vector<ClassDetection>> DecodeOutputs(
    OutputLayout layout, const std::vector<cv::Mat>& outputs,
    const OutputDecoding& decoding) {
  switch (layout) {
    case OUTPUT_LAYOUT_CLASSIFY_REGRESS:
      return DecodeClassifyRegress(outputs, decoding);
    case OUTPUT_LAYOUT_CENTER_GRID:
      return DecodeCenterGrid(outputs, decoding);
    case OUTPUT_LAYOUT_SSD:
      return DecodeSsd(outputs, decoding);
    case OUTPUT_LAYOUT_YOLO:
      return DecodeYolo(outputs, decoding);
    default:
      return absl::InvalidArgumentError(
          absl::StrCat(OutputLayout_Name(layout), " is not a detector layout"));
  }
}

}  // namespace diverlink::perception
