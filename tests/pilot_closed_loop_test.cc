// SPDX-License-Identifier: Apache-2.0
//
// The pilot's closed loop through a real diverlinkd on loopback: the sim
// renders what the simulated Aqua's camera sees, the pilot streams it, the
// server's CNN detector and gesture detector answer, and the pilot's
// commands move the robot. The diver swims an S-curve for 120 s, then
// turns and signs STOP HOVER 5 GO, and the robot hovers for 50 s.
//
// This is a regression test on validation seed 2000002, one of the seeds
// the gains were chosen on: held-out figures come from the reserved test
// seeds, run by `diverlink-pilot --camera=sim:...` and reported in
// docs/pilot.md (they fall short of the targets). The plots go to
// the test's temp folder.

#include <cstdlib>
#include <string>

#include "absl/time/clock.h"
#include "client/pilot/closed_loop.h"
#include "client/pilot/config.h"
#include "client/pilot/controller.h"
#include "client/pilot/session_link.h"
#include "client/pilot/sim_world.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "sim/simulation.h"
#include "tests/server_process.h"

namespace diverlink::pilot {
namespace {

TEST(PilotClosedLoopTest, FollowsTheDiverThenHoversWhenTold) {
  auto server = testing::ServerProcess::Start({});
  ASSERT_TRUE(server.ok()) << server.status();
  absl::StatusOr<sim::Scenario> scenario = sim::Simulation::LoadScenario(
      DIVERLINK_SOURCE_DIR "/config/scenarios/follow-s-curve.textproto");
  ASSERT_TRUE(scenario.ok()) << scenario.status();
  scenario->set_seed(2000002);

  PilotConfig config = DefaultPilotConfig();
  config.mutable_server()->set_address((*server)->address());
  config.mutable_camera()->set_source("sim:test");
  config.mutable_link()->set_target("sim");
  config.mutable_snapshots()->set_directory(testing::MakeTempDir());
  auto controller = Controller::Create(config, nullptr);
  ASSERT_TRUE(controller.ok()) << controller.status();
  auto world = SimWorld::Create(*scenario, sim::AquaDynamics{}, absl::Now());
  ASSERT_TRUE(world.ok()) << world.status();
  v1::OpenSession open;
  open.set_session_id("closed-loop");
  *open.mutable_pipelines() = config.server().pipelines();
  *open.mutable_decoder() = config.server().decoder();
  SessionLink session(grpc::CreateChannel((*server)->address(),
                                          grpc::InsecureChannelCredentials()),
                      open, ReconnectPolicy{}, nullptr, nullptr);
  ClosedLoopOptions options;
  options.follow_until_s = 120;
  auto report =
      RunClosedLoop(config, options, **world, session, **controller, nullptr);
  ASSERT_TRUE(report.ok()) << report.status();
  const std::string plots = testing::MakeTempDir();
  ASSERT_TRUE(
      WriteClosedLoopPlots(*report, config.servo().target_size(), plots).ok());
  std::printf("closed loop (seed 2000002): %s\nplots in %s\n",
              ClosedLoopSummary(*report).c_str(), plots.c_str());

  EXPECT_EQ(report->follow_frames, 1200);
  // The target: the box centre in the central third on >= 90 %.
  EXPECT_GE(report->centred_share, 0.90);
  // The size target (+-30 % on >= 80 %) is not met: the kicking fins swing
  // the box by about that much (docs/pilot.md). Held near where it stands
  // on this seed (58 % with the diver model of 2026-12-18, 52 % before) so
  // that a regression shows.
  EXPECT_GE(report->size_share, 0.45);
  EXPECT_GE(report->detected_share, 0.90);
  // The rendered gestures, read by the server's gesture detector, make the
  // instruction, and the robot hovers its 50 s without drifting.
  ASSERT_EQ(report->instructions.size(), 1u);
  EXPECT_EQ(report->instructions[0].text(), "STOP HOVER 50s GO");
  EXPECT_NEAR(report->hover_s, 50.0, 0.1);
  EXPECT_LT(report->hover_drift_m, 0.05);
  for (const TickRecord& tick : report->ticks) {
    if (tick.time_s > report->hover_start_s + 1 &&
        tick.time_s < report->hover_start_s + report->hover_s) {
      ASSERT_TRUE(tick.command.IsHover()) << tick.time_s;
    }
  }
  // Every tick sent a command, in sequence, at the 20 Hz control rate
  // (sim time) whatever the camera's 10 fps: two per frame.
  ASSERT_FALSE(report->ticks.empty());
  for (size_t i = 0; i < report->ticks.size(); ++i) {
    EXPECT_EQ(report->ticks[i].command.sequence, i + 1);
    if (i > 0) {
      EXPECT_NEAR(report->ticks[i].time_s - report->ticks[i - 1].time_s, 0.05,
                  1e-9);
    }
  }
  EXPECT_NEAR(static_cast<double>(report->ticks.size()), 2.0 * report->frames,
              1.0);
  EXPECT_EQ((*server)->Stop(), 0) << (*server)->Log();
}

}  // namespace
}  // namespace diverlink::pilot
