// SPDX-License-Identifier: Apache-2.0
//
// Reads a detector network's raw output tensors into boxes that keep the
// network's class index (ClassDetection), one function per OutputLayout of
// detector_model.proto. What a class index means is the caller's business:
// OnnxDetector maps "diver" and "robot" to ObjectClass, the gesture
// detector maps gesture names to fsm::Gesture. Pure functions on cv::Mat
// blobs, so every layout is tested without a network.

#ifndef DIVERLINK_PERCEPTION_DETECTOR_OUTPUTS_H_
#define DIVERLINK_PERCEPTION_DETECTOR_OUTPUTS_H_

#include <vector>

#include "absl/status/statusor.h"
#include "opencv2/core.hpp"
#include "perception/detector_model.pb.h"

namespace diverlink::perception {

// One box of one of the network's classes.
struct ClassDetection {
  cv::Rect2f box;        // Image pixels, clipped to the image.
  int class_index = 0;   // Into the description's class_names.
  float confidence = 0;  // In [0, 1].
};

struct OutputDecoding {
  cv::Size input;  // The network's input size.
  cv::Size image;  // The frame's size: boxes are scaled from input to it.
  // One entry per class index of the network's outputs: whether its boxes
  // are reported (false: read and ignored, e.g. background).
  std::vector<bool> reported;
  float score_threshold = 0.5f;
  float nms_iou = 0;  // 0: the best box of each class only.
  // Whether an object's class is left to a later reader (the gesture CNN
  // re-reading the detector's hands). Then each location (cell, prior,
  // row; the whole image for CLASSIFY_REGRESS) scores the sum of its
  // reported classes' scores, at most 1, and is named by the best of them;
  // suppression is across classes. So an object the network is sure of but
  // splits between two look-alike classes (four and five at a low
  // resolution) is still found.
  bool any_class = false;
};

// OUTPUT_LAYOUT_CLASSIFY_REGRESS: outputs {logits [1, n], boxes [1, 4n]}.
absl::StatusOr<std::vector<ClassDetection>> DecodeClassifyRegress(
    const std::vector<cv::Mat>& outputs, const OutputDecoding& decoding);

// OUTPUT_LAYOUT_CENTER_GRID: outputs {centres [1, n, H, W], boxes [1, 4, H,
// W]}; a detection at each cell whose centre score beats its 3x3
// neighbours and the threshold.
absl::StatusOr<std::vector<ClassDetection>> DecodeCenterGrid(
    const std::vector<cv::Mat>& outputs, const OutputDecoding& decoding);

// OUTPUT_LAYOUT_SSD: outputs {boxes [1, N, 4] in [0, 1] of the input,
// scores [1, N, n]}; every (box, class) pair above the threshold, then
// non-maximum suppression.
absl::StatusOr<std::vector<ClassDetection>> DecodeSsd(
    const std::vector<cv::Mat>& outputs, const OutputDecoding& decoding);

// OUTPUT_LAYOUT_YOLO: output {rows [1, N, 5 + n]: centre x, centre y, width,
// height in input pixels, objectness, class probabilities}; each row's best
// class scores objectness x probability, then non-maximum suppression.
absl::StatusOr<std::vector<ClassDetection>> DecodeYolo(
    const std::vector<cv::Mat>& outputs, const OutputDecoding& decoding);

// The decoder of `layout` (any of the four detector layouts above) on
// `outputs`. INVALID_ARGUMENT for another layout (a classifier's) or
// outputs of the wrong number or shape.
absl::StatusOr<std::vector<ClassDetection>> DecodeOutputs(
    OutputLayout layout, const std::vector<cv::Mat>& outputs,
    const OutputDecoding& decoding);

// Greedy non-maximum suppression of `detections` (any order): keeps the
// most confident, drops boxes of its class index (of any class when
// `across_classes`) overlapping it by more than `nms_iou` (with 0: keeps
// one per class, or one in all). Result most confident first.
std::vector<ClassDetection> SuppressOverlaps(
    std::vector<ClassDetection> detections, float nms_iou,
    bool across_classes = false);

float Iou(const cv::Rect2f& a, const cv::Rect2f& b);

}  // namespace diverlink::perception

#endif  // DIVERLINK_PERCEPTION_DETECTOR_OUTPUTS_H_
