// SPDX-License-Identifier: Apache-2.0
//
// A simulated Aqua-class robot for closed-loop runs: 5-DOF kinematics (roll,
// pitch and yaw rates; forward and vertical speed) where each control drives
// its velocity with a first-order response, against quadratic drag, within
// the robot's limits; its autopilot levels the roll. Its front camera's pose
// is what the renderer draws from.
//
// Not thread-safe.

#ifndef DIVERLINK_SIM_AQUA_H_
#define DIVERLINK_SIM_AQUA_H_

#include <Eigen/Core>

#include "sim/camera.h"

namespace diverlink::sim {

// Normalised controls in [-1, 1] (larger values are clamped). yaw > 0 turns
// right, pitch > 0 raises the nose, roll > 0 lowers the right side,
// heave > 0 rises, speed > 0 goes forward.
struct AquaControls {
  double roll = 0, pitch = 0, yaw = 0, heave = 0, speed = 0;
};

struct AquaDynamics {
  double max_speed_mps = 0.8;
  double max_heave_mps = 0.4;
  double max_yaw_rate_dps = 40;
  double max_pitch_rate_dps = 25;
  double max_roll_rate_dps = 30;
  // Time constants of the velocities' response to a command step.
  double speed_tau_s = 1.0;
  double heave_tau_s = 1.0;
  double rate_tau_s = 0.3;
  // Quadratic drag on forward and vertical speed, 1/m.
  double drag_per_m = 0.3;
  double max_pitch_deg = 40;
  // The autopilot brings the roll back to level with this time constant.
  double roll_level_tau_s = 1.5;
  // The camera sits this far ahead of the robot's centre.
  double camera_ahead_m = 0.35;
  // Floor and surface keep-out margin.
  double clearance_m = 0.3;
};

struct AquaState {
  Eigen::Vector3d position = Eigen::Vector3d(0, 0, -2);
  double yaw = 0;    // Radians from +y, positive to the left (camera.h).
  double pitch = 0;  // Radians, nose up.
  double roll = 0;
  double speed = 0;                                    // Forward, m/s.
  double heave = 0;                                    // Up, m/s.
  double yaw_rate = 0, pitch_rate = 0, roll_rate = 0;  // rad/s.
};

class Aqua {
 public:
  // `floor_depth_m`: the water is between z = -floor_depth_m and 0.
  Aqua(const AquaDynamics& dynamics, const AquaState& start,
       double floor_depth_m);

  // Advances the robot by `dt_s` under `controls`.
  void Step(const AquaControls& controls, double dt_s);

  const AquaState& state() const { return state_; }
  CameraPose camera() const;

 private:
  AquaDynamics dynamics_;
  AquaState state_;
  double floor_depth_m_;
};

}  // namespace diverlink::sim

#endif  // DIVERLINK_SIM_AQUA_H_
