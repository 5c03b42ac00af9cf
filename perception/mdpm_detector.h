// SPDX-License-Identifier: Apache-2.0
//
// The MDPM tracker (mdpm.h) behind the DiverDetector interface, so that a
// session runs it like any other diver detector. Keeps the tracker's slide
// of frames: one per video stream, not thread-safe.

#ifndef DIVERLINK_PERCEPTION_MDPM_DETECTOR_H_
#define DIVERLINK_PERCEPTION_MDPM_DETECTOR_H_

#include <vector>

#include "perception/diver_detector.h"
#include "perception/mdpm.h"

namespace diverlink::perception {

class MdpmDiverDetector : public DiverDetector {
 public:
  // `params` must pass ValidateMdpmParams.
  explicit MdpmDiverDetector(const MdpmParams& params) : tracker_(params) {}

  // At most one diver: the box of the best periodic trajectory, with the
  // tracker's confidence. Nothing while the first T frames bootstrap.
  absl::StatusOr<std::vector<Detection>> Detect(const cv::Mat& bgr,
                                                absl::Time time) override;
  void Reset() override { tracker_.Reset(); }
  bool needs_sequence() const override { return true; }

 private:
  MdpmTracker tracker_;
};

}  // namespace diverlink::perception

#endif  // DIVERLINK_PERCEPTION_MDPM_DETECTOR_H_
