// SPDX-License-Identifier: Apache-2.0
//
// Reads a detector network's raw output tensors into Detections, one
// function per OutputLayout of detector_model.proto. Pure functions on
// cv::Mat blobs, so every layout is tested without a network.

#ifndef DIVERLINK_PERCEPTION_DETECTOR_OUTPUTS_H_
#define DIVERLINK_PERCEPTION_DETECTOR_OUTPUTS_H_

#include <optional>
#include <vector>

#include "absl/status/statusor.h"
#include "opencv2/core.hpp"
#include "perception/diver_detector.h"

namespace diverlink::perception {

struct OutputDecoding {
  cv::Size input;  // The network's input size.
  cv::Size image;  // The frame's size: boxes are scaled from input to it.
  // What each of the network's class indices reports (nullopt: ignored,
  // e.g. background).
  std::vector<std::optional<ObjectClass>> classes;
  float score_threshold = 0.5f;
  float nms_iou = 0;  // 0: the best box of each class only.
};

// OUTPUT_LAYOUT_CLASSIFY_REGRESS: outputs {logits [1, n], boxes [1, 4n]}.
absl::StatusOr<std::vector<Detection>> DecodeClassifyRegress(
    const std::vector<cv::Mat>& outputs, const OutputDecoding& decoding);

// OUTPUT_LAYOUT_CENTER_GRID: outputs {centres [1, n, H, W], boxes [1, 4, H,
// W]}; a detection at each cell whose centre score beats its 3x3
// neighbours and the threshold.
absl::StatusOr<std::vector<Detection>> DecodeCenterGrid(
    const std::vector<cv::Mat>& outputs, const OutputDecoding& decoding);

// OUTPUT_LAYOUT_SSD: outputs {boxes [1, N, 4] in [0, 1] of the input,
// scores [1, N, n]}; every (box, class) pair above the threshold, then
// non-maximum suppression.
absl::StatusOr<std::vector<Detection>> DecodeSsd(
    const std::vector<cv::Mat>& outputs, const OutputDecoding& decoding);

// OUTPUT_LAYOUT_YOLO: output {rows [1, N, 5 + n]: centre x, centre y, width,
// height in input pixels, objectness, class probabilities}; each row's best
// class scores objectness x probability, then non-maximum suppression.
absl::StatusOr<std::vector<Detection>> DecodeYolo(
    const std::vector<cv::Mat>& outputs, const OutputDecoding& decoding);

// Greedy per-class non-maximum suppression of `detections` (any order):
// keeps the most confident, drops boxes of its class overlapping it by
// more than `nms_iou` (with 0: keeps one per class). Result most confident
// first.
std::vector<Detection> SuppressOverlaps(std::vector<Detection> detections,
                                        float nms_iou);

float Iou(const cv::Rect2f& a, const cv::Rect2f& b);

}  // namespace diverlink::perception

#endif  // DIVERLINK_PERCEPTION_DETECTOR_OUTPUTS_H_
