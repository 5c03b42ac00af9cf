// SPDX-License-Identifier: Apache-2.0
#include "perception/gesture_recognizer.h"

#include <algorithm>
#include <cmath>

#include "perception/detector_outputs.h"

namespace diverlink::perception {
namespace {

float CentreX(const cv::Rect2f& box) { return box.x + box.width / 2; }

}  // namespace

std::vector<HandDetection> AssignSides(std::vector<HandCandidate> candidates,
                                       int image_width,
                                       float min_same_class_gap) {
  std::vector<HandDetection> hands;
  if (candidates.empty()) return hands;
  std::stable_sort(candidates.begin(), candidates.end(),
                   [](const HandCandidate& a, const HandCandidate& b) {
                     return a.confidence > b.confidence;
                   });
  const HandCandidate& first = candidates.front();
  const HandCandidate* second = nullptr;
  const float min_gap = min_same_class_gap * static_cast<float>(image_width);
  for (size_t i = 1; i < candidates.size() && second == nullptr; ++i) {
    const HandCandidate& c = candidates[i];
    const bool elsewhere =
        c.gesture != first.gesture
            ? Iou(c.box, first.box) <= kMaxSameHandIou
            : std::abs(CentreX(c.box) - CentreX(first.box)) >= min_gap;
    if (elsewhere) {
      second = &c;
    }
  }
  auto detection = [](const HandCandidate& c, HandSide side) {
    return HandDetection{c.box, c.gesture, side, c.confidence, std::nullopt};
  };
  if (second == nullptr) {
    // The diver's left hand is on the image's right.
    const bool image_right = CentreX(first.box) >= image_width / 2.0f;
    hands.push_back(
        detection(first, image_right ? HandSide::kLeft : HandSide::kRight));
    return hands;
  }
  const bool first_is_image_right = CentreX(first.box) >= CentreX(second->box);
  const HandCandidate& diver_left = first_is_image_right ? first : *second;
  const HandCandidate& diver_right = first_is_image_right ? *second : first;
  hands.push_back(detection(diver_left, HandSide::kLeft));
  hands.push_back(detection(diver_right, HandSide::kRight));
  return hands;
}

std::optional<fsm::GesturePair> TokenOf(
    const std::vector<HandDetection>& hands) {
  const HandDetection* left = nullptr;
  const HandDetection* right = nullptr;
  for (const HandDetection& h : hands) {
    (h.side == HandSide::kLeft ? left : right) = &h;
  }
  if (left == nullptr || right == nullptr) return std::nullopt;
  return fsm::GesturePair{left->gesture, right->gesture};
}

}  // namespace diverlink::perception
