// SPDX-License-Identifier: Apache-2.0
//
// The interface every hand-gesture recognizer implements (region selection
// + the 32x32 CNN, an end-to-end detector, a lab's own model): a frame in,
// the diver's hands out, each with its box, gesture, side and confidence.
// Sides are the diver's own: the camera faces the diver, so the diver's
// left hand is on the image's right (shared/spec/gestures.md).
//
// A recognizer may keep state across frames (the region selector caches
// where the hands were), so one instance serves one video stream and is not
// thread-safe.

#ifndef DIVERLINK_PERCEPTION_GESTURE_RECOGNIZER_H_
#define DIVERLINK_PERCEPTION_GESTURE_RECOGNIZER_H_

#include <optional>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "fsm/grammar.h"
#include "opencv2/core.hpp"

namespace diverlink::perception {

enum class HandSide { kLeft, kRight };  // The diver's own.

struct HandDetection {
  cv::Rect2f box;  // Image pixels, clipped to the image.
  fsm::Gesture gesture = fsm::Gesture::kZero;
  HandSide side = HandSide::kLeft;
  float confidence = 0;  // In [0, 1].
  // Set when the hand was read from a marker card (markers.h).
  std::optional<int> marker_id;
};

class GestureRecognizer {
 public:
  virtual ~GestureRecognizer() = default;

  // The diver's hands in one BGR8 frame captured at `time` (non-decreasing
  // across calls): at most one per side. An error means the frame could not
  // be analysed and changed no state.
  virtual absl::StatusOr<std::vector<HandDetection>> Recognize(
      const cv::Mat& bgr, absl::Time time) = 0;

  // Forgets what earlier frames taught (a new stream, a gap in the video).
  virtual void Reset() = 0;
};

// A hand found in the image before sides are known.
struct HandCandidate {
  cv::Rect2f box;
  fsm::Gesture gesture = fsm::Gesture::kZero;
  float confidence = 0;
};

// The default `min_same_class_gap` of AssignSides: gestures.md's 50 px at
// the authors' 800 px wide frames.
inline constexpr float kMinSameClassGap = 50.0f / 800.0f;

// Two candidates of different classes overlapping by more than this IoU
// are two readings of one hand.
inline constexpr float kMaxSameHandIou = 0.3f;

// Picks the diver's two hands among `candidates` (any order) and names their
// sides, as gestures.md says: the most confident candidate is one hand; the
// other is the most confident remaining candidate that is elsewhere: of
// another class, not overlapping the first by more than
// kMaxSameHandIou (a detector's second reading of the same hand is not the
// other hand), or, of the same class, with its centre at least
// `min_same_class_gap` x image width away horizontally (two detections of
// one hand are not two hands). Then the hand on the image's right is the
// diver's left. A lone hand gets the side of the image half it is in.
std::vector<HandDetection> AssignSides(std::vector<HandCandidate> candidates,
                                       int image_width,
                                       float min_same_class_gap);

// The token the hands make: set only when both sides are present.
std::optional<fsm::GesturePair> TokenOf(
    const std::vector<HandDetection>& hands);

}  // namespace diverlink::perception

#endif  // DIVERLINK_PERCEPTION_GESTURE_RECOGNIZER_H_
