// SPDX-License-Identifier: Apache-2.0
//
// A PID controller for one axis of the visual servo: output limits,
// anti-windup that stops the integral at the output's limit, a derivative taken
// on the measurement (no kick when the set-point changes) and low-pass
// filtered, and dt from the measurements' own timestamps.
//
// Not thread-safe.

#ifndef DIVERLINK_CLIENT_PILOT_PID_H_
#define DIVERLINK_CLIENT_PILOT_PID_H_

#include <optional>

#include "absl/status/status.h"
#include "absl/time/time.h"

namespace diverlink::pilot {

struct PidGains {
  double kp = 0;
  double ki = 0;  // Per second.
  double kd = 0;  // Seconds.
  // Time constant of the derivative's first-order low-pass filter.
  double derivative_filter_s = 0.2;
  // Output limits; the integral term never pushes the output past them.
  double output_min = -1;
  double output_max = 1;
  // Gaps longer than this between two updates (a lost target, a dropped
  // link) restart the derivative and do not integrate across the gap.
  double max_dt_s = 1.0;
};

// INVALID_ARGUMENT naming the field for negative gains or filter time,
// output_min > output_max, or max_dt_s <= 0.
absl::Status ValidatePidGains(const PidGains& gains);

class Pid {
 public:
  explicit Pid(const PidGains& gains) : gains_(gains) {}

  // Returns the output for `measurement` against `setpoint` at `time`.
  // The first update after construction or Reset() has no derivative and
  // no integral step. A time not after the previous update's changes
  // nothing and returns the previous output.
  double Update(double setpoint, double measurement, absl::Time time);

  // Forgets the history (integral, derivative, last time); the next update
  // starts afresh, as on re-acquiring a lost target.
  void Reset();

  void set_gains(const PidGains& gains) { gains_ = gains; }
  const PidGains& gains() const { return gains_; }
  double integral() const { return integral_; }
  double output() const { return output_; }

 private:
  PidGains gains_;
  std::optional<absl::Time> last_time_;
  double last_measurement_ = 0;
  double integral_ = 0;  // Sum of ki * error * dt: in output units.
  double filtered_derivative_ = 0;
  double output_ = 0;
};

}  // namespace diverlink::pilot

#endif  // DIVERLINK_CLIENT_PILOT_PID_H_
