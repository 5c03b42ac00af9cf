// SPDX-License-Identifier: Apache-2.0

#include "eval/mdpm_metrics.h"

#include <cmath>

namespace diverlink::eval {
namespace {

double Percent(int64_t part, int64_t whole) {
  return whole > 0
             ? 100.0 * static_cast<double>(part) / static_cast<double>(whole)
             : 0.0;
}

bool HasBox(const std::optional<cv::Rect>& r) {
  return r.has_value() && r->width > 0 && r->height > 0;
}

}  // namespace

double Iou(const cv::Rect& a, const cv::Rect& b) {
  if (a.width <= 0 || a.height <= 0 || b.width <= 0 || b.height <= 0) return 0;
  const double inter = (a & b).area();
  const double uni = static_cast<double>(a.area()) + b.area() - inter;
  return uni > 0 ? inter / uni : 0;
}

bool CentreInside(const cv::Rect& box, const cv::Rect& label) {
  if (box.width <= 0 || box.height <= 0 || label.width <= 0 ||
      label.height <= 0) {
    return false;
  }
  const double cx = box.x + 0.5 * box.width;
  const double cy = box.y + 0.5 * box.height;
  return cx >= label.x && cx < label.x + label.width && cy >= label.y &&
         cy < label.y + label.height;
}

bool Matches(const cv::Rect& box, const cv::Rect& label,
             const MatchRule& rule) {
  return Iou(box, label) >= rule.min_iou ||
         (rule.centre_inside_counts && CentreInside(box, label));
}

bool MdpmMatches(const cv::Rect& box, const cv::Rect& label, double min_iou) {
  return Matches(box, label, MatchRule{min_iou, true});
}

Outcome Classify(const std::optional<cv::Rect>& detection,
                 const std::optional<cv::Rect>& label, const MatchRule& rule) {
  const bool detected = HasBox(detection);
  if (!HasBox(label)) {
    return detected ? Outcome::kFalseAlarm : Outcome::kTrueNegative;
  }
  if (!detected) return Outcome::kMissed;
  return Matches(*detection, *label, rule) ? Outcome::kPositive
                                           : Outcome::kWrong;
}

Outcome DetectionCounts::Add(const std::optional<cv::Rect>& detection,
                             const std::optional<cv::Rect>& label,
                             const MatchRule& rule) {
  const Outcome o = Classify(detection, label, rule);
  switch (o) {
    case Outcome::kPositive: {
      const double iou = Iou(*detection, *label);
      ++positive;
      iou_sum_positive += iou;
      iou_sum_all += iou;
      log_size_ratio_sum_positive +=
          0.5 *
          std::log(detection->area() / static_cast<double>(label->area()));
      break;
    }
    case Outcome::kMissed:
      ++missed;
      break;
    case Outcome::kWrong:
      ++wrong;
      iou_sum_all += Iou(*detection, *label);
      break;
    case Outcome::kFalseAlarm:
      ++diver_free;
      ++false_alarms;
      break;
    case Outcome::kTrueNegative:
      ++diver_free;
      break;
  }
  return o;
}

DetectionCounts& DetectionCounts::operator+=(const DetectionCounts& other) {
  positive += other.positive;
  missed += other.missed;
  wrong += other.wrong;
  diver_free += other.diver_free;
  false_alarms += other.false_alarms;
  iou_sum_positive += other.iou_sum_positive;
  iou_sum_all += other.iou_sum_all;
  log_size_ratio_sum_positive += other.log_size_ratio_sum_positive;
  return *this;
}

double DetectionCounts::positive_pct() const {
  return Percent(positive, labelled());
}
double DetectionCounts::missed_pct() const {
  return Percent(missed, labelled());
}
double DetectionCounts::wrong_pct() const { return Percent(wrong, labelled()); }
double DetectionCounts::false_alarm_pct() const {
  return Percent(false_alarms, diver_free);
}
double DetectionCounts::mean_iou_positive() const {
  return positive > 0 ? iou_sum_positive / static_cast<double>(positive) : 0;
}
double DetectionCounts::mean_iou_all() const {
  return labelled() > 0 ? iou_sum_all / static_cast<double>(labelled()) : 0;
}
double DetectionCounts::size_ratio_positive() const {
  return positive > 0 ? std::exp(log_size_ratio_sum_positive /
                                 static_cast<double>(positive))
                      : 1;
}

}  // namespace diverlink::eval
