// SPDX-License-Identifier: Apache-2.0
//
// The sim as the pilot's world: a scenario rendered from the camera of a
// simulated Aqua, which is also the pilot's link (its commands move the
// robot, and so the camera). Time is the sim's own, so a closed-loop run is
// repeatable and runs as fast as the renderer and the server allow.
//
// Not thread-safe.

#ifndef DIVERLINK_CLIENT_PILOT_SIM_WORLD_H_
#define DIVERLINK_CLIENT_PILOT_SIM_WORLD_H_

#include <memory>

#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "client/frame_source.h"
#include "client/pilot/aqua_link.h"
#include "sim/aqua.h"
#include "sim/renderer.h"
#include "sim/simulation.h"

namespace diverlink::pilot {

class SimWorld : public AquaLink {
 public:
  // The robot starts where the scenario's camera is. Frame i is captured
  // at `epoch` + i / fps.
  static absl::StatusOr<std::unique_ptr<SimWorld>> Create(
      const sim::Scenario& scenario, const sim::AquaDynamics& dynamics,
      absl::Time epoch);

  int frames() const { return simulation_.frames(); }
  double fps() const { return simulation_.fps(); }
  absl::Time epoch() const { return epoch_; }
  absl::Time FrameTime(int frame) const;

  // Renders `frame` from where the robot is now; fills `truth` if given.
  client::CapturedFrame Capture(int frame, sim::FrameTruth* truth);

  // Latches the controls; Advance moves the robot under them.
  absl::Status Send(const AquaCommand& command) override;
  void Advance(double dt_s) { aqua_.Step(controls_, dt_s); }

  const sim::Aqua& aqua() const { return aqua_; }
  const sim::Simulation& simulation() const { return simulation_; }

 private:
  SimWorld(sim::Simulation simulation, const sim::AquaDynamics& dynamics,
           absl::Time epoch);

  sim::Simulation simulation_;
  sim::Renderer renderer_;
  sim::Aqua aqua_;
  sim::AquaControls controls_;
  absl::Time epoch_;
};

// The Aqua's start state for a scenario's camera.
sim::AquaState AquaStartFor(const sim::Simulation& simulation,
                            const sim::AquaDynamics& dynamics);

}  // namespace diverlink::pilot

#endif  // DIVERLINK_CLIENT_PILOT_SIM_WORLD_H_
