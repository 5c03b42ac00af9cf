// SPDX-License-Identifier: Apache-2.0
//
// The simulated Aqua (sim/aqua.h) and the closed-loop diver of a scenario
// (a swimmer who stops, turns to the camera, comes closer and signs).

#include <cmath>

#include "gtest/gtest.h"
#include "sim/aqua.h"
#include "sim/simulation.h"

namespace diverlink::sim {
namespace {

TEST(AquaTest, SpeedFollowsACommandStepToItsDragLimitedValue) {
  AquaDynamics d;
  Aqua aqua(d, AquaState{}, 10);
  AquaControls full;
  full.speed = 2.0;                                    // Clamped to 1.
  for (int i = 0; i < 20; ++i) aqua.Step(full, 0.05);  // One time constant.
  const double after_tau = aqua.state().speed;
  EXPECT_GT(after_tau, 0.5 * d.max_speed_mps);
  EXPECT_LT(after_tau, 0.7 * d.max_speed_mps);
  for (int i = 0; i < 400; ++i) aqua.Step(full, 0.05);
  EXPECT_LT(aqua.state().speed, d.max_speed_mps);  // Drag holds it below.
  EXPECT_GT(aqua.state().speed, 0.75 * d.max_speed_mps);
  EXPECT_GT(aqua.state().position.y(), 10);  // Forward is +y at yaw 0.
}

TEST(AquaTest, APositiveYawTurnsRightAndTheCameraTurnsWithIt) {
  Aqua aqua(AquaDynamics{}, AquaState{}, 10);
  AquaControls right;
  right.yaw = 0.5;
  for (int i = 0; i < 40; ++i) aqua.Step(right, 0.05);
  EXPECT_LT(aqua.state().yaw, 0);  // Leftward-positive yaw falls.
  // The optical axis now points right of +y.
  EXPECT_GT(aqua.camera().rotation.col(2).x(), 0.1f);
}

TEST(AquaTest, StaysInTheWaterAndLevelsItsRoll) {
  Aqua aqua(AquaDynamics{}, AquaState{}, 3);
  AquaControls up;
  up.heave = 1;
  up.roll = 1;
  for (int i = 0; i < 400; ++i) aqua.Step(up, 0.05);
  EXPECT_LE(aqua.state().position.z(), -0.3 + 1e-9);
  const double rolled = aqua.state().roll;
  for (int i = 0; i < 200; ++i) aqua.Step(AquaControls{}, 0.05);
  EXPECT_LT(std::abs(aqua.state().roll), 0.1 * std::abs(rolled));
}

TEST(SwimmerSignsTest, TheDiverStopsTurnsToTheCameraComesCloserAndSigns) {
  Scenario sc;
  sc.set_preset("reef");
  sc.set_seed(2000001);
  sc.set_frames(200);
  sc.set_fps(10);
  Swimmer* sw = sc.add_swimmer();
  sw->mutable_start()->set_y(4);
  sw->mutable_start()->set_z(-2);
  sw->set_path(PATH_S_CURVE);
  SwimmerSigns* signs = sw->mutable_signs();
  signs->set_after_s(5);
  signs->set_turn_s(2);
  signs->set_instruction("STOP HOVER 5 GO");
  signs->set_hold_frames(10);
  signs->set_approach_m(2);
  auto sim = Simulation::Create(sc);
  ASSERT_TRUE(sim.ok()) << sim.status();
  ASSERT_EQ(sim->scripts().size(), 1u);
  const std::vector<ScriptedToken>& script = sim->scripts()[0];
  ASSERT_EQ(script.size(), 4u);
  EXPECT_EQ(script[0].first_frame, 70);  // After stopping and turning.
  EXPECT_EQ(script[1].name, "HOVER");

  CameraPose camera;
  camera.position = Eigen::Vector3f(0, 0, -2);
  const Diver swimming = sim->At(40, camera).divers[0];
  EXPECT_FALSE(swimming.left_gesture.has_value());
  EXPECT_FLOAT_EQ(swimming.pitch, 0);
  const Diver signing = sim->At(script[1].first_frame, camera).divers[0];
  EXPECT_NEAR(signing.pitch, M_PI / 2, 1e-5);
  ASSERT_TRUE(signing.left_gesture.has_value());
  EXPECT_EQ(*signing.left_gesture, fsm::Gesture::kFive);
  EXPECT_EQ(*signing.right_gesture, fsm::Gesture::kFive);
  // Facing the camera, 2 m away across the water.
  const Eigen::Vector3f to_camera = camera.position - signing.hip;
  EXPECT_NEAR(std::hypot(to_camera.x(), to_camera.y()), 2.0, 0.1);
  const Eigen::Vector2f facing(-std::sin(signing.heading),
                               std::cos(signing.heading));
  EXPECT_GT(
      facing.dot(Eigen::Vector2f(to_camera.x(), to_camera.y()).normalized()),
      0.99f);
  // Done signing: arms relaxed.
  const Diver after = sim->At(script.back().last_frame + 20, camera).divers[0];
  EXPECT_FALSE(after.left_gesture.has_value());
}

TEST(SwimmerSignsTest, AnInstructionThatDoesNotParseIsRefused) {
  Scenario sc;
  Swimmer* sw = sc.add_swimmer();
  sw->mutable_signs()->set_instruction("STOP WARP GO");
  auto sim = Simulation::Create(sc);
  EXPECT_EQ(sim.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(sim.status().message().find("WARP"), std::string::npos);
}

}  // namespace
}  // namespace diverlink::sim
