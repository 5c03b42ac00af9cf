// SPDX-License-Identifier: Apache-2.0

#include "client/pilot/pid.h"

#include <algorithm>

#include "absl/strings/str_cat.h"

namespace diverlink::pilot {

absl::Status ValidatePidGains(const PidGains& g) {
  auto negative = [](const char* name, double value) {
    return absl::InvalidArgumentError(absl::StrCat(
        "PID gains: ", name, " must not be negative, got ", value));
  };
  if (g.kp < 0) return negative("kp", g.kp);
  if (g.ki < 0) return negative("ki", g.ki);
  if (g.kd < 0) return negative("kd", g.kd);
  if (g.derivative_filter_s < 0) {
    return negative("derivative_filter_s", g.derivative_filter_s);
  }
  if (g.output_min > g.output_max) {
    return absl::InvalidArgumentError(
        absl::StrCat("PID gains: output_min ", g.output_min,
                     " is above output_max ", g.output_max));
  }
  if (g.max_dt_s <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("PID gains: max_dt_s must be positive, got ", g.max_dt_s));
  }
  return absl::OkStatus();
}

double Pid::Update(double setpoint, double measurement, absl::Time time) {
  const double error = setpoint - measurement;
  if (last_time_ && time <= *last_time_) return output_;
  double dt = 0;
  if (last_time_) dt = absl::ToDoubleSeconds(time - *last_time_);
  if (dt > gains_.max_dt_s) {
    // Too long a gap: the old measurement says nothing about the rate now.
    dt = 0;
    filtered_derivative_ = 0;
  }
  if (dt > 0) {
    // On the measurement, not the error: a set-point step gives no kick.
    const double rate = -(measurement - last_measurement_) / dt;
    const double alpha = dt / (gains_.derivative_filter_s + dt);
    filtered_derivative_ += alpha * (rate - filtered_derivative_);
  }
  last_time_ = time;
  last_measurement_ = measurement;

  const double p = gains_.kp * error;
  const double d = gains_.kd * filtered_derivative_;
  // Anti-windup: the integral grows only as far as the output's limit
  // allows, so it cannot wind up while the robot already does all it can
  // (and never jumps back when the limit is reached from inside).
  const double step = gains_.ki * error * dt;
  double next = integral_ + step;
  const double room_high = gains_.output_max - p - d;
  const double room_low = gains_.output_min - p - d;
  if (step > 0 && next > room_high) next = std::max(integral_, room_high);
  if (step < 0 && next < room_low) next = std::min(integral_, room_low);
  // The integral alone never exceeds the output range either.
  integral_ = std::clamp(next, gains_.output_min, gains_.output_max);
  output_ = std::clamp(p + integral_ + d, gains_.output_min, gains_.output_max);
  return output_;
}

void Pid::Reset() {
  last_time_.reset();
  last_measurement_ = 0;
  integral_ = 0;
  filtered_derivative_ = 0;
  output_ = 0;
}

}  // namespace diverlink::pilot
