// SPDX-License-Identifier: Apache-2.0

#include "client/pilot/servo.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"

namespace diverlink::pilot {
namespace {

absl::Status Prefixed(const char* axis, absl::Status status) {
  if (status.ok()) return status;
  return absl::InvalidArgumentError(
      absl::StrCat("servo.", axis, ": ", status.message()));
}

}  // namespace

absl::Status ValidateServoSettings(const ServoSettings& s) {
  for (auto [name, gains] : {std::pair{"yaw", &s.yaw},
                             {"pitch", &s.pitch},
                             {"speed", &s.speed},
                             {"heave", &s.heave}}) {
    if (absl::Status st = Prefixed(name, ValidatePidGains(*gains)); !st.ok()) {
      return st;
    }
  }
  if (!(s.target_size > 0 && s.target_size <= 1)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "servo.target_size must be in (0, 1], got ", s.target_size));
  }
  if (!(s.aim_from_top >= 0 && s.aim_from_top <= 1)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "servo.aim_from_top must be in [0, 1], got ", s.aim_from_top));
  }
  if (s.lost_hold < absl::ZeroDuration() ||
      s.lost_decay < absl::ZeroDuration()) {
    return absl::InvalidArgumentError(
        "servo.lost_hold and servo.lost_decay must not be negative");
  }
  return absl::OkStatus();
}

ServoErrors MeasureBox(const NormalizedBox& box, double aim_from_top) {
  ServoErrors e;
  e.horizontal = (box.x_min + box.x_max) - 1.0;  // 2 * (centre - 0.5).
  // 2 * (0.5 - aim): image y grows down.
  e.vertical = 1.0 - 2.0 * (box.y_min + aim_from_top * (box.y_max - box.y_min));
  const double area = std::max(0.0, box.x_max - box.x_min) *
                      std::max(0.0, box.y_max - box.y_min);
  e.size = std::sqrt(area);
  return e;
}

VisualServo::VisualServo(const ServoSettings& settings)
    : settings_(settings),
      yaw_(settings.yaw),
      pitch_(settings.pitch),
      speed_(settings.speed),
      heave_(settings.heave) {}

void VisualServo::set_max_speed(double max_speed) {
  settings_.speed.output_max = max_speed;
  speed_.set_gains(settings_.speed);
}

void VisualServo::Observe(absl::Time capture_time,
                          const std::optional<NormalizedBox>& diver) {
  if (!diver) {
    if (last_seen_ && capture_time - *last_seen_ > settings_.lost_hold) {
      lost_ = true;
    }
    return;
  }
  if (lost_) {
    // The old history (and a derivative across the gap) says nothing now.
    yaw_.Reset();
    pitch_.Reset();
    speed_.Reset();
    heave_.Reset();
    lost_ = false;
  }
  last_seen_ = capture_time;
  errors_ = MeasureBox(*diver, settings_.aim_from_top);
  // Set-point 0 for the offsets; the measurement is minus the offset so
  // that a diver right of centre gives a positive (rightward) yaw.
  command_.yaw = yaw_.Update(0, -errors_.horizontal, capture_time);
  command_.pitch = pitch_.Update(0, -errors_.vertical, capture_time);
  command_.heave = heave_.Update(0, -errors_.vertical, capture_time);
  // Too small a diver (far away) means speed up.
  command_.speed =
      speed_.Update(settings_.target_size, errors_.size, capture_time);
}

AquaCommand VisualServo::Command(absl::Time now) const {
  AquaCommand out;
  if (!last_seen_) return out;
  const absl::Duration unseen = now - *last_seen_;
  double gain = 1;
  if (unseen > settings_.lost_hold) {
    const double decay = absl::ToDoubleSeconds(settings_.lost_decay);
    const double into = absl::ToDoubleSeconds(unseen - settings_.lost_hold);
    gain = decay > 0 ? std::max(0.0, 1.0 - into / decay) : 0.0;
  }
  out.yaw = gain * command_.yaw;
  out.pitch = gain * command_.pitch;
  out.heave = gain * command_.heave;
  out.speed = gain * command_.speed;
  return out;
}

}  // namespace diverlink::pilot
