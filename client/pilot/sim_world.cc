// SPDX-License-Identifier: Apache-2.0

#include "client/pilot/sim_world.h"

#include <cmath>
#include <utility>

namespace diverlink::pilot {

sim::AquaState AquaStartFor(const sim::Simulation& simulation,
                            const sim::AquaDynamics& dynamics) {
  const sim::CameraPose& camera = simulation.camera();
  // The optical axis is the robot's nose.
  const Eigen::Vector3d forward = camera.rotation.col(2).cast<double>();
  sim::AquaState s;
  s.yaw = std::atan2(-forward.x(), forward.y());
  s.pitch = std::asin(std::clamp(forward.z(), -1.0, 1.0));
  s.position =
      camera.position.cast<double>() - dynamics.camera_ahead_m * forward;
  return s;
}

SimWorld::SimWorld(sim::Simulation simulation,
                   const sim::AquaDynamics& dynamics, absl::Time epoch)
    : simulation_(std::move(simulation)),
      renderer_(simulation_.intrinsics(), simulation_.environment()),
      aqua_(dynamics, AquaStartFor(simulation_, dynamics),
            simulation_.environment().floor_depth_m),
      epoch_(epoch) {}

absl::StatusOr<std::unique_ptr<SimWorld>> SimWorld::Create(
    const sim::Scenario& scenario, const sim::AquaDynamics& dynamics,
    absl::Time epoch) {
  absl::StatusOr<sim::Simulation> simulation =
      sim::Simulation::Create(scenario);
  if (!simulation.ok()) return simulation.status();
  return std::unique_ptr<SimWorld>(
      new SimWorld(std::move(*simulation), dynamics, epoch));
}

absl::Time SimWorld::FrameTime(int frame) const {
  return epoch_ + absl::Seconds(frame / simulation_.fps());
}

client::CapturedFrame SimWorld::Capture(int frame, sim::FrameTruth* truth) {
  client::CapturedFrame f;
  f.index = frame;
  f.bgr = renderer_.Render(simulation_.At(frame, aqua_.camera()), frame, truth);
  f.time = FrameTime(frame);
  return f;
}

absl::Status SimWorld::Send(const AquaCommand& c) {
  controls_ = {c.roll, c.pitch, c.yaw, c.heave, c.speed};
  return absl::OkStatus();
}

}  // namespace diverlink::pilot
