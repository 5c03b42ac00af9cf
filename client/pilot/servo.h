// SPDX-License-Identifier: Apache-2.0
//
// The visual servo of the paper's "Visual Servoing Controller": the tracked
// diver's box becomes yaw, pitch, forward-speed and vertical-speed commands
// through four PIDs. Errors are normalised: the box centre's offset from the
// image centre in [-1, 1] (yaw: right of centre > 0; pitch and heave: above
// centre > 0, for a point at a set height of the box, so that a diver who
// signs can be framed with the hands, not the fins, in the middle) and the
// apparent size sqrt(box area / image area) against a
// target size. A lost target holds the last command briefly, then decays to
// hover; re-acquiring restarts the PIDs' history.
//
// Not thread-safe.

#ifndef DIVERLINK_CLIENT_PILOT_SERVO_H_
#define DIVERLINK_CLIENT_PILOT_SERVO_H_

#include <optional>

#include "absl/status/status.h"
#include "absl/time/time.h"
#include "client/pilot/aqua_link.h"
#include "client/pilot/pid.h"

namespace diverlink::pilot {

struct ServoSettings {
  PidGains yaw;
  PidGains pitch;
  PidGains speed;
  PidGains heave;
  double target_size = 0.3;
  // Which height of the box is brought to the image centre: 0 its top, 0.5
  // its centre, 1 its bottom.
  double aim_from_top = 0.5;
  absl::Duration lost_hold = absl::Seconds(1);
  absl::Duration lost_decay = absl::Seconds(2);
};

// INVALID_ARGUMENT naming the field.
absl::Status ValidateServoSettings(const ServoSettings& settings);

// A diver box normalised to [0, 1] of the image width and height.
struct NormalizedBox {
  double x_min = 0, y_min = 0, x_max = 0, y_max = 0;
};

// What the servo measured on the last observation.
struct ServoErrors {
  double horizontal = 0;  // Box centre right of the image centre, [-1, 1].
  double vertical = 0;    // Aim point above the image centre, [-1, 1].
  double size = 0;        // Apparent size, sqrt(box area / image area).
};

// The servo's errors for `box`, aiming at `aim_from_top` of its height.
ServoErrors MeasureBox(const NormalizedBox& box, double aim_from_top = 0.5);

class VisualServo {
 public:
  explicit VisualServo(const ServoSettings& settings);

  // One analysed frame: the diver's box, or nullopt when no diver was seen.
  // Times must increase; the PIDs take dt from them.
  void Observe(absl::Time capture_time,
               const std::optional<NormalizedBox>& diver);

  // The following command at `now`: the PIDs' last output while the target
  // is seen (or lost for at most lost_hold), then decaying linearly to
  // hover over lost_decay. Only the five controls are set.
  AquaCommand Command(absl::Time now) const;

  // A changed set-point (a PARAM instruction); applies from the next
  // observation. The speed PID has no derivative kick from it.
  void set_target_size(double size) { settings_.target_size = size; }
  // The speed PID's upper output limit (a PARAM instruction).
  void set_max_speed(double max_speed);
  const ServoSettings& settings() const { return settings_; }

  bool target_seen() const { return last_seen_.has_value(); }
  const ServoErrors& last_errors() const { return errors_; }

 private:
  ServoSettings settings_;
  Pid yaw_, pitch_, speed_, heave_;
  std::optional<absl::Time> last_seen_;
  bool lost_ = true;  // Whether the PIDs must restart on the next sighting.
  ServoErrors errors_;
  AquaCommand command_;
};

}  // namespace diverlink::pilot

#endif  // DIVERLINK_CLIENT_PILOT_SERVO_H_
