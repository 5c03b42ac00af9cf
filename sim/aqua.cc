// SPDX-License-Identifier: Apache-2.0

#include "sim/aqua.h"

#include <algorithm>
#include <cmath>

namespace diverlink::sim {
namespace {

constexpr double kDeg = M_PI / 180.0;

// First-order response of `value` towards `target` over `dt`.
double Respond(double value, double target, double tau, double dt) {
  return tau > 0 ? value + (target - value) * (1.0 - std::exp(-dt / tau))
                 : target;
}

}  // namespace

Aqua::Aqua(const AquaDynamics& dynamics, const AquaState& start,
           double floor_depth_m)
    : dynamics_(dynamics), state_(start), floor_depth_m_(floor_depth_m) {}

void Aqua::Step(const AquaControls& c, double dt) {
  if (dt <= 0) return;
  const AquaDynamics& d = dynamics_;
  AquaState& s = state_;
  auto unit = [](double v) { return std::clamp(v, -1.0, 1.0); };
  s.yaw_rate = Respond(s.yaw_rate, unit(c.yaw) * d.max_yaw_rate_dps * kDeg,
                       d.rate_tau_s, dt);
  s.pitch_rate =
      Respond(s.pitch_rate, unit(c.pitch) * d.max_pitch_rate_dps * kDeg,
              d.rate_tau_s, dt);
  s.roll_rate = Respond(s.roll_rate, unit(c.roll) * d.max_roll_rate_dps * kDeg,
                        d.rate_tau_s, dt);
  s.speed =
      Respond(s.speed, unit(c.speed) * d.max_speed_mps, d.speed_tau_s, dt);
  s.heave =
      Respond(s.heave, unit(c.heave) * d.max_heave_mps, d.heave_tau_s, dt);
  s.speed -= d.drag_per_m * s.speed * std::abs(s.speed) * dt;
  s.heave -= d.drag_per_m * s.heave * std::abs(s.heave) * dt;

  s.yaw -= s.yaw_rate * dt;  // A right turn lowers the leftward yaw angle.
  s.pitch = std::clamp(s.pitch + s.pitch_rate * dt, -d.max_pitch_deg * kDeg,
                       d.max_pitch_deg * kDeg);
  s.roll += s.roll_rate * dt;
  if (d.roll_level_tau_s > 0) s.roll *= std::exp(-dt / d.roll_level_tau_s);

  const Eigen::Vector3d forward(-std::sin(s.yaw) * std::cos(s.pitch),
                                std::cos(s.yaw) * std::cos(s.pitch),
                                std::sin(s.pitch));
  s.position += dt * (s.speed * forward + s.heave * Eigen::Vector3d::UnitZ());
  s.position.z() = std::clamp(s.position.z(), -floor_depth_m_ + d.clearance_m,
                              -d.clearance_m);
}

CameraPose Aqua::camera() const {
  CameraPose pose;
  const AquaState& s = state_;
  const Eigen::Vector3d forward(-std::sin(s.yaw) * std::cos(s.pitch),
                                std::cos(s.yaw) * std::cos(s.pitch),
                                std::sin(s.pitch));
  pose.position =
      (s.position + dynamics_.camera_ahead_m * forward).cast<float>();
  pose.rotation = CameraPose::LookRotation(static_cast<float>(s.yaw),
                                           static_cast<float>(s.pitch),
                                           static_cast<float>(s.roll));
  return pose;
}

}  // namespace diverlink::sim
