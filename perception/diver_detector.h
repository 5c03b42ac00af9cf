// SPDX-License-Identifier: Apache-2.0
//
// The interface every diver detector implements (the CNN, MDPM, a lab's own
// ONNX model): a frame in, boxes of divers and robots out. A detector may
// keep state across frames (MDPM needs a sequence), so one instance serves
// one video stream and is not thread-safe; stateless detectors say so with
// needs_sequence() == false and may then answer for single images.

#ifndef DIVERLINK_PERCEPTION_DIVER_DETECTOR_H_
#define DIVERLINK_PERCEPTION_DIVER_DETECTOR_H_

#include <vector>

#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "opencv2/core.hpp"

namespace diverlink::perception {

enum class ObjectClass { kDiver, kRobot };

struct Detection {
  cv::Rect2f box;  // Image pixels, clipped to the image.
  ObjectClass object_class = ObjectClass::kDiver;
  float confidence = 0;  // In [0, 1].
};

class DiverDetector {
 public:
  virtual ~DiverDetector() = default;

  // The detections in one BGR8 frame captured at `time` (non-decreasing
  // across calls), most confident first. An error means the frame could not
  // be analysed (e.g. a model failure) and changed no state.
  virtual absl::StatusOr<std::vector<Detection>> Detect(const cv::Mat& bgr,
                                                        absl::Time time) = 0;

  // Forgets what earlier frames taught (a new stream, a gap in the video).
  virtual void Reset() = 0;

  // True when detections need earlier frames (a single image finds nothing).
  virtual bool needs_sequence() const = 0;
};

}  // namespace diverlink::perception

#endif  // DIVERLINK_PERCEPTION_DIVER_DETECTOR_H_
