// SPDX-License-Identifier: Apache-2.0
//
// The pilot's link to the robot: one AquaCommand per control tick, sent
// through an adapter (the simulated Aqua, a UDP JSON sender for a bridge on
// the robot, a ROS 1 publisher, or none for a dry run on recorded footage).
// Aqua has five controls; roll stabilisation
// and hovering are its autopilot's job, so an all-zero command means
// "hover in place".

#ifndef DIVERLINK_CLIENT_PILOT_AQUA_LINK_H_
#define DIVERLINK_CLIENT_PILOT_AQUA_LINK_H_

#include <cstdint>

#include "absl/status/status.h"
#include "absl/time/time.h"

namespace diverlink::pilot {

// Each control is normalised to [-1, 1] of the robot's own limits.
// Signs, in the robot's body frame: roll > 0 lowers the right side,
// pitch > 0 raises the nose, yaw > 0 turns right (clockwise seen from
// above), heave > 0 rises, speed > 0 moves forward.
struct AquaCommand {
  double roll = 0;
  double pitch = 0;
  double yaw = 0;
  double heave = 0;
  double speed = 0;
  absl::Time time = absl::UnixEpoch();  // When the tick issued it.
  uint64_t sequence = 0;                // Per link, from 1, no gaps.

  bool IsHover() const {
    return roll == 0 && pitch == 0 && yaw == 0 && heave == 0 && speed == 0;
  }
};

// Sends commands to a robot. Implementations are called from the control
// thread only; they need not be thread-safe.
class AquaLink {
 public:
  virtual ~AquaLink() = default;
  // Sends one command. An error is reported (and counted) by the caller; the
  // next tick sends again, so a transient failure loses one command only.
  virtual absl::Status Send(const AquaCommand& command) = 0;
};

// A dry run: no robot is attached (replaying a recorded dive, trying the
// demo on one's own footage), so commands are counted and dropped.
class NoRobotLink final : public AquaLink {
 public:
  absl::Status Send(const AquaCommand& command) override {
    ++sent_;
    last_ = command;
    return absl::OkStatus();
  }
  int64_t sent() const { return sent_; }
  const AquaCommand& last() const { return last_; }

 private:
  int64_t sent_ = 0;
  AquaCommand last_;
};

}  // namespace diverlink::pilot

#endif  // DIVERLINK_CLIENT_PILOT_AQUA_LINK_H_
