// SPDX-License-Identifier: Apache-2.0
//
// Per-frame counting of diver detections (../shared/spec/metrics.md): a
// box detector's report is positive at IoU >= 0.5 with the labelled diver
// box (kBoxRule); MDPM's, whose box covers the flippers rather than the
// whole body, at IoU >= 0.2 or with its centre inside the label
// (kMdpmRule).
//
// Plain value types; no state beyond the counts. Not synchronised.

#ifndef DIVERLINK_EVAL_MDPM_METRICS_H_
#define DIVERLINK_EVAL_MDPM_METRICS_H_

#include <cstdint>
#include <optional>

#include "opencv2/core.hpp"

namespace diverlink::eval {

// Intersection over union of two pixel boxes (exclusive ends, as cv::Rect);
// 0 when either is empty or they do not overlap.
double Iou(const cv::Rect& a, const cv::Rect& b);

// Whether the centre of `box` (x + width / 2, y + height / 2) lies inside
// `label` (half-open: [x, x + width) x [y, y + height)). False for an empty
// box or label.
bool CentreInside(const cv::Rect& box, const cv::Rect& label);

// The MDPM rule: IoU(box, label) >= min_iou, or the centre of `box` inside
// `label`.
inline constexpr double kMdpmMinIou = 0.2;
bool MdpmMatches(const cv::Rect& box, const cv::Rect& label,
                 double min_iou = kMdpmMinIou);

// What a reported box must do to count as positive.
struct MatchRule {
  double min_iou;
  bool centre_inside_counts;
};
inline constexpr MatchRule kMdpmRule{kMdpmMinIou, true};
inline constexpr MatchRule kBoxRule{0.5, false};
bool Matches(const cv::Rect& box, const cv::Rect& label, const MatchRule& rule);

enum class Outcome {
  kPositive,      // Diver labelled; a box reported that passes the rule.
  kMissed,        // Diver labelled; nothing reported.
  kWrong,         // Diver labelled; a box reported that fails the rule.
  kFalseAlarm,    // No diver; a box reported.
  kTrueNegative,  // No diver; nothing reported.
};

// One frame: `label` is the diver box (nullopt or empty: no diver in the
// frame), `detection` the reported box (nullopt: none).
Outcome Classify(const std::optional<cv::Rect>& detection,
                 const std::optional<cv::Rect>& label,
                 const MatchRule& rule = kMdpmRule);

// Counts over frames. positive + missed + wrong = labelled frames.
struct DetectionCounts {
  int64_t positive = 0;
  int64_t missed = 0;
  int64_t wrong = 0;
  int64_t diver_free = 0;       // Frames without a labelled diver.
  int64_t false_alarms = 0;     // Of those, frames with a box reported.
  double iou_sum_positive = 0;  // IoU summed over positive frames.
  double iou_sum_all = 0;       // Over all labelled frames (0 for missed ones).
  // log(sqrt(box area / label area)) summed over positive frames: a box
  // that overlaps well can still be too small, which a servo holding the
  // diver's apparent size then turns into a robot too close.
  double log_size_ratio_sum_positive = 0;

  // Classifies one frame and counts it; returns its outcome.
  Outcome Add(const std::optional<cv::Rect>& detection,
              const std::optional<cv::Rect>& label,
              const MatchRule& rule = kMdpmRule);
  DetectionCounts& operator+=(const DetectionCounts& other);

  int64_t labelled() const { return positive + missed + wrong; }
  // Percentages of the labelled frames (0 when there are none).
  double positive_pct() const;
  double missed_pct() const;
  double wrong_pct() const;
  // Percentage of the diver-free frames with a false alarm.
  double false_alarm_pct() const;
  // Mean IoU over positive frames, and over all labelled frames.
  double mean_iou_positive() const;
  double mean_iou_all() const;
  // Geometric mean over positive frames of the box's apparent size against
  // the label's, sqrt(area / label area): below 1, boxes smaller than the
  // labels (1 when there are no positive frames).
  double size_ratio_positive() const;
};

}  // namespace diverlink::eval

#endif  // DIVERLINK_EVAL_MDPM_METRICS_H_
