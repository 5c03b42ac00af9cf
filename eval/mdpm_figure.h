// SPDX-License-Identifier: Apache-2.0
//
// A picture of one MDPM detection, like the paper's figure: the T windows
// of the detected trajectory drawn on the last frame (oldest blue, newest
// red, joined in time order) with the detection and the labelled boxes, the
// strip of the T window crops (the spatio-temporal volume unrolled), the
// trajectory's values over time and their amplitude spectrum with the
// 1-2 Hz band and the threshold delta marked.

#ifndef DIVERLINK_EVAL_MDPM_FIGURE_H_
#define DIVERLINK_EVAL_MDPM_FIGURE_H_

#include <string>
#include <vector>

#include "opencv2/core.hpp"
#include "perception/mdpm.h"

namespace diverlink::eval {

struct FigureInfo {
  std::string title;    // One line above the frame.
  std::string feature;  // What the values are.
  cv::Rect label;       // The diver's whole-body box (empty: none).
  cv::Rect flippers;    // The fins' box (empty: none).
  perception::MdpmParams params;
};

// `slide`: the T frames of the detection, oldest first (BGR8, one size).
// The windows' geometry is recomputed as MdpmTracker lays them out.
cv::Mat TrajectoryFigure(const std::vector<cv::Mat>& slide,
                         const perception::MdpmDetection& detection,
                         const FigureInfo& info);

}  // namespace diverlink::eval

#endif  // DIVERLINK_EVAL_MDPM_FIGURE_H_
