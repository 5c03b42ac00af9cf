// SPDX-License-Identifier: Apache-2.0

#include "perception/box_tracker.h"

#include <algorithm>
#include <cmath>

#include "Eigen/Cholesky"
#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"

namespace diverlink::perception {
namespace {

using Measurement = Eigen::Matrix<double, 4, 1>;
using MeasurementCovariance = Eigen::Matrix<double, 4, 4>;
using Gain = Eigen::Matrix<double, 8, 4>;

// The narrowest a box may become: an edge's noise must never carry it past
// the opposite edge.
constexpr double kMinSidePx = 1.0;

double Square(double v) { return v * v; }

// sqrt(width * height), never below kMinSidePx so that the noises never
// vanish.
double Size(double width, double height) {
  return std::max(kMinSidePx, std::sqrt(std::max(0.0, width * height)));
}

// Keeps x_max >= x_min + kMinSidePx (and y alike). A box that got narrower
// than that is re-centred at kMinSidePx, and its two edges' velocities are
// averaged so that a prediction does not push them through each other
// again.
void KeepOrdered(Eigen::Matrix<double, 8, 1>& x) {
  for (int axis = 0; axis < 2; ++axis) {
    const double lo = x(axis), hi = x(axis + 2);
    if (hi - lo >= kMinSidePx) continue;
    const double mid = (lo + hi) / 2;
    x(axis) = mid - kMinSidePx / 2;
    x(axis + 2) = mid + kMinSidePx / 2;
    const double v = (x(axis + 4) + x(axis + 6)) / 2;
    x(axis + 4) = v;
    x(axis + 6) = v;
  }
}

cv::Rect2f Clip(double x_min, double y_min, double x_max, double y_max,
                cv::Size image) {
  const double x0 = std::clamp(x_min, 0.0, static_cast<double>(image.width));
  const double y0 = std::clamp(y_min, 0.0, static_cast<double>(image.height));
  const double x1 = std::clamp(x_max, x0, static_cast<double>(image.width));
  const double y1 = std::clamp(y_max, y0, static_cast<double>(image.height));
  return cv::Rect2f(static_cast<float>(x0), static_cast<float>(y0),
                    static_cast<float>(x1 - x0), static_cast<float>(y1 - y0));
}

float Iou(const cv::Rect2f& a, const cv::Rect2f& b) {
  const float inter = (a & b).area();
  const float total = a.area() + b.area() - inter;
  return total > 0 ? inter / total : 0;
}

}  // namespace

absl::Status ValidateBoxTrackerParams(const BoxTrackerParams& p) {
  auto bad = [](absl::string_view what) {
    return absl::InvalidArgumentError(absl::StrCat("box_tracker: ", what));
  };
  // Written so that NaN fails every check.
  if (!(p.process_noise > 0 && std::isfinite(p.process_noise)))
    return bad("process_noise must be positive and finite");
  if (!(p.measurement_noise > 0 && std::isfinite(p.measurement_noise)))
    return bad("measurement_noise must be positive and finite");
  if (!(p.initial_velocity_noise > 0 &&
        std::isfinite(p.initial_velocity_noise))) {
    return bad("initial_velocity_noise must be positive and finite");
  }
  if (!(p.iou_gate >= 0 && p.iou_gate < 1))
    return bad("iou_gate must be in [0, 1)");
  if (p.max_coast < absl::ZeroDuration() || p.max_coast > absl::Seconds(60))
    return bad("max_coast must be in [0, 60 s]");
  if (p.min_hits < 1 || p.min_hits > 100) return bad("min_hits must be 1-100");
  if (!(p.min_start_confidence >= 0 && p.min_start_confidence <= 1))
    return bad("min_start_confidence must be in [0, 1]");
  if (p.max_tracks < 1 || p.max_tracks > 1000)
    return bad("max_tracks must be 1-1000");
  return absl::OkStatus();
}

std::optional<Track> PrimaryDiver(const std::vector<Track>& tracks) {
  const Track* best = nullptr;
  for (const Track& t : tracks) {
    if (t.object_class != ObjectClass::kDiver) continue;
    if (best == nullptr || t.age > best->age ||
        (t.age == best->age &&
         (t.hits > best->hits || (t.hits == best->hits && t.id < best->id)))) {
      best = &t;
    }
  }
  if (best == nullptr) return std::nullopt;
  return *best;
}

BoxTracker::BoxTracker(const BoxTrackerParams& params) : params_(params) {
  filters_.reserve(params_.max_tracks);
}

void BoxTracker::Reset() {
  filters_.clear();
  latest_ = absl::InfinitePast();
}

void BoxTracker::Predict(Filter& f, absl::Time time) const {
  if (time <= f.time) return;
  const double dt = absl::ToDoubleSeconds(time - f.time);
  f.time = time;
  Covariance transition = Covariance::Identity();
  transition.topRightCorner<4, 4>().diagonal().setConstant(dt);
  f.x = transition * f.x;
  // Continuous white-noise acceleration integrated over dt.
  const double q =
      Square(params_.process_noise * Size(f.x(2) - f.x(0), f.x(3) - f.x(1)));
  Covariance noise = Covariance::Zero();
  noise.topLeftCorner<4, 4>().diagonal().setConstant(q * dt * dt * dt / 3);
  noise.topRightCorner<4, 4>().diagonal().setConstant(q * dt * dt / 2);
  noise.bottomLeftCorner<4, 4>().diagonal().setConstant(q * dt * dt / 2);
  noise.bottomRightCorner<4, 4>().diagonal().setConstant(q * dt);
  f.p = transition * f.p * transition.transpose() + noise;
  KeepOrdered(f.x);
}

void BoxTracker::Correct(Filter& f, const cv::Rect2f& box) const {
  const Measurement z(box.x, box.y, box.x + box.width, box.y + box.height);
  // The noise scales with the track's predicted size, not the detection's:
  // scaled by each detection's own size, the small boxes of a kick cycle
  // counted for more than the large ones and the track shrank.
  const double r = Square(params_.measurement_noise *
                          Size(f.x(2) - f.x(0), f.x(3) - f.x(1)));
  const MeasurementCovariance s =
      f.p.topLeftCorner<4, 4>() + r * MeasurementCovariance::Identity();
  // K = P H' S^-1 with H = [I 0]; P and S are symmetric.
  const Gain k = s.llt().solve(f.p.topRows<4>()).transpose();
  f.x += k * (z - f.x.head<4>());
  // Joseph form: stays symmetric and positive definite in rounding.
  Covariance i_kh = Covariance::Identity();
  i_kh.leftCols<4>() -= k;
  f.p = i_kh * f.p * i_kh.transpose() + r * k * k.transpose();
  KeepOrdered(f.x);
}

void BoxTracker::Start(const Detection& d, const cv::Rect2f& box,
                       absl::Time time) {
  Filter& f = filters_.emplace_back();
  f.x << box.x, box.y, box.x + box.width, box.y + box.height, 0, 0, 0, 0;
  const double size = Size(box.width, box.height);
  f.p = Covariance::Zero();
  f.p.topLeftCorner<4, 4>().diagonal().setConstant(
      Square(params_.measurement_noise * size));
  f.p.bottomRightCorner<4, 4>().diagonal().setConstant(
      Square(params_.initial_velocity_noise * size));
  f.id = 0;
  f.object_class = d.object_class;
  f.confidence = d.confidence;
  f.hits = 1;
  f.misses = 0;
  f.first_seen = time;
  f.last_hit = time;
  f.time = time;
  f.predicted = box;
  f.matched = true;
}

std::vector<Track> BoxTracker::Update(const std::vector<Detection>& detections,
                                      absl::Time time, cv::Size image) {
  latest_ = std::max(latest_, time);
  time = latest_;
  if (image != image_) {
    filters_.clear();
    image_ = image;
  }

  // Tracks past the coasting bound go before predicting, so no prediction
  // spans more than max_coast; so do tracks predicted out of the image,
  // where no detection can join them.
  std::erase_if(filters_, [&](const Filter& f) {
    return time - f.last_hit > params_.max_coast;
  });
  for (Filter& f : filters_) {
    Predict(f, time);
    f.predicted = Clip(f.x(0), f.x(1), f.x(2), f.x(3), image_);
    f.matched = false;
  }
  std::erase_if(filters_,
                [](const Filter& f) { return f.predicted.area() <= 0; });

  const int n = static_cast<int>(detections.size());
  boxes_.resize(n);
  used_.assign(n, 0);
  for (int j = 0; j < n; ++j) {
    const cv::Rect2f& b = detections[j].box;
    const bool finite = std::isfinite(b.x) && std::isfinite(b.y) &&
                        std::isfinite(b.width) && std::isfinite(b.height) &&
                        std::isfinite(detections[j].confidence);
    boxes_[j] = finite ? Clip(b.x, b.y, b.x + b.width, b.y + b.height, image_)
                       : cv::Rect2f();
    if (boxes_[j].area() <= 0) used_[j] = 1;
  }

  // Greedy association, the pair of highest IoU first. It can differ from
  // an optimal assignment (Hungarian) only where two tracks of one class
  // compete for the same detections, i.e. overlapping divers: few, and
  // rarely for long.
  candidates_.clear();
  for (int i = 0; i < static_cast<int>(filters_.size()); ++i) {
    for (int j = 0; j < n; ++j) {
      if (used_[j] || detections[j].object_class != filters_[i].object_class)
        continue;
      const float iou = Iou(filters_[i].predicted, boxes_[j]);
      if (iou > params_.iou_gate) candidates_.push_back({iou, i, j});
    }
  }
  std::sort(candidates_.begin(), candidates_.end(),
            [](const Candidate& a, const Candidate& b) {
              if (a.iou != b.iou) return a.iou > b.iou;
              if (a.filter != b.filter) return a.filter < b.filter;
              return a.detection < b.detection;
            });
  for (const Candidate& c : candidates_) {
    Filter& f = filters_[c.filter];
    if (f.matched || used_[c.detection]) continue;
    used_[c.detection] = 1;
    Correct(f, boxes_[c.detection]);
    f.matched = true;
    f.confidence = detections[c.detection].confidence;
    ++f.hits;
    f.misses = 0;
    f.last_hit = time;
  }

  for (Filter& f : filters_) {
    if (!f.matched) ++f.misses;
  }
  // An unconfirmed track that missed is more likely a false detection than
  // a diver: it does not coast.
  std::erase_if(filters_,
                [](const Filter& f) { return !f.matched && f.id == 0; });

  order_.clear();
  for (int j = 0; j < n; ++j) {
    if (!used_[j] && detections[j].confidence >= params_.min_start_confidence) {
      order_.push_back(j);
    }
  }
  // The most confident detections get the last free places.
  std::sort(order_.begin(), order_.end(), [&](int a, int b) {
    if (detections[a].confidence != detections[b].confidence)
      return detections[a].confidence > detections[b].confidence;
    return a < b;
  });
  for (int j : order_) {
    if (static_cast<int>(filters_.size()) >= params_.max_tracks) break;
    Start(detections[j], boxes_[j], time);
  }

  std::vector<Track> tracks;
  for (Filter& f : filters_) {
    if (f.id == 0 && f.hits >= params_.min_hits) f.id = next_id_++;
    if (f.id == 0) continue;
    Track& t = tracks.emplace_back();
    t.id = f.id;
    t.box = Clip(f.x(0), f.x(1), f.x(2), f.x(3), image_);
    t.object_class = f.object_class;
    t.coasting = !f.matched;
    t.confidence = f.confidence;
    if (t.coasting && params_.max_coast > absl::ZeroDuration()) {
      const double left =
          1.0 - absl::FDivDuration(time - f.last_hit, params_.max_coast);
      t.confidence = static_cast<float>(f.confidence * std::max(0.0, left));
    }
    t.velocity = cv::Point2f(static_cast<float>((f.x(4) + f.x(6)) / 2),
                             static_cast<float>((f.x(5) + f.x(7)) / 2));
    t.hits = f.hits;
    t.misses = f.misses;
    t.age = time - f.first_seen;
  }
  std::sort(tracks.begin(), tracks.end(), [](const Track& a, const Track& b) {
    if (a.confidence != b.confidence) return a.confidence > b.confidence;
    return a.id < b.id;
  });
  return tracks;
}

}  // namespace diverlink::perception
