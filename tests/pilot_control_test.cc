// SPDX-License-Identifier: Apache-2.0
//
// The pilot's controller without any transport: the PIDs (step response,
// saturation and anti-windup, derivative kick), the visual servo and its
// lost-target behaviour, the watchdog, the slew limit and the distance held
// while the diver signs.

#include <cmath>
#include <limits>
#include <map>

#include "absl/functional/function_ref.h"
#include "absl/time/time.h"
#include "client/pilot/config.h"
#include "client/pilot/controller.h"
#include "client/pilot/pid.h"
#include "client/pilot/servo.h"
#include "gtest/gtest.h"

namespace diverlink::pilot {
namespace {

const absl::Time kT0 = absl::FromUnixSeconds(1000);

absl::Time At(double s) { return kT0 + absl::Seconds(s); }

// A first-order plant x' = (u - x) / tau, driven by `pid` at `dt`.
double SimulateStep(Pid& pid, double setpoint, double seconds, double dt,
                    double tau, double* overshoot = nullptr) {
  double x = 0, peak = 0;
  for (double t = 0; t < seconds; t += dt) {
    const double u = pid.Update(setpoint, x, At(t));
    x += (u - x) / tau * dt;
    peak = std::max(peak, x);
  }
  if (overshoot) *overshoot = peak - setpoint;
  return x;
}

TEST(PidTest, StepResponseSettlesOnTheSetPointWithIntegralAction) {
  PidGains g;
  g.kp = 1.0;
  g.ki = 1.0;
  g.kd = 0.05;
  Pid pid(g);
  double overshoot;
  const double x = SimulateStep(pid, 0.5, 20, 0.05, 0.5, &overshoot);
  EXPECT_NEAR(x, 0.5, 0.01);
  EXPECT_LT(overshoot, 0.15);
}

TEST(PidTest, ProportionalOnlyLeavesTheSteadyStateErrorTheoryPredicts) {
  PidGains g;
  g.kp = 1.0;
  Pid pid(g);
  // Plant gain 1, loop gain 1: x settles at kp / (1 + kp) of the set-point.
  EXPECT_NEAR(SimulateStep(pid, 0.6, 20, 0.05, 0.5), 0.3, 0.01);
}

TEST(PidTest, OutputIsClampedToItsLimits) {
  PidGains g;
  g.kp = 10;
  g.output_min = -0.4;
  g.output_max = 0.7;
  Pid pid(g);
  EXPECT_DOUBLE_EQ(pid.Update(1, 0, At(0)), 0.7);
  EXPECT_DOUBLE_EQ(pid.Update(-1, 0, At(0.1)), -0.4);
}

TEST(PidTest, IntegralDoesNotWindUpWhileSaturated) {
  PidGains g;
  g.kp = 0.5;
  g.ki = 2.0;
  Pid pid(g);
  // A plant that cannot move (stuck against an obstacle) for 30 s.
  for (int i = 0; i <= 300; ++i) pid.Update(1.0, 0.0, At(i * 0.1));
  EXPECT_DOUBLE_EQ(pid.output(), 1.0);
  // The integral stopped growing once the output saturated: P 0.5 plus an
  // integral of at most 0.5 plus one step.
  EXPECT_LE(pid.integral(), 0.5 + 2.0 * 0.1 + 1e-9);
  // Released past the set-point, the output turns round at once instead of
  // unwinding 30 s of integral.
  EXPECT_LT(pid.Update(1.0, 1.5, At(30.1)), 0.3);
  EXPECT_LT(pid.Update(1.0, 1.5, At(30.2)), 0.2);
}

TEST(PidTest, SetPointStepGivesNoDerivativeKick) {
  PidGains g;
  g.kp = 0.1;
  g.kd = 2.0;
  g.derivative_filter_s = 0;
  g.output_min = -10;
  g.output_max = 10;
  Pid pid(g);
  pid.Update(0, 0.2, At(0));
  pid.Update(0, 0.2, At(0.1));
  // The set-point jumps by 1: only the proportional term moves.
  const double out = pid.Update(1, 0.2, At(0.2));
  EXPECT_NEAR(out, 0.1 * 0.8, 1e-9);
  // A measurement step does move the derivative: -kd * 0.5 / 0.1.
  const double moved = pid.Update(1, 0.7, At(0.3));
  EXPECT_NEAR(moved, 0.1 * 0.3 - 2.0 * 0.5 / 0.1, 1e-9);
}

TEST(PidTest, DerivativeIsLowPassFiltered) {
  PidGains g;
  g.kd = 1.0;
  g.derivative_filter_s = 0.4;
  g.output_min = -100;
  g.output_max = 100;
  Pid unfiltered_pid([&] {
    PidGains u = g;
    u.derivative_filter_s = 0;
    return u;
  }());
  Pid pid(g);
  pid.Update(0, 0, At(0));
  unfiltered_pid.Update(0, 0, At(0));
  // A one-sample spike of the measurement (a noisy box).
  const double filtered = pid.Update(0, 0.3, At(0.1));
  const double raw = unfiltered_pid.Update(0, 0.3, At(0.1));
  EXPECT_NEAR(raw, -3.0, 1e-9);
  EXPECT_NEAR(filtered, -3.0 * 0.1 / 0.5, 1e-9);
}

TEST(PidTest, TimeFromTheMeasurementsNotTheCallRate) {
  PidGains g;
  g.ki = 1.0;
  Pid a(g), b(g);
  // Same 1 s of error 0.2, once in 10 updates and once in 2.
  for (int i = 0; i <= 10; ++i) a.Update(0.2, 0, At(i * 0.1));
  b.Update(0.2, 0, At(0));
  b.Update(0.2, 0, At(1.0));
  EXPECT_NEAR(a.integral(), 0.2, 1e-9);
  EXPECT_NEAR(b.integral(), 0.2, 1e-9);
  // A repeated or older timestamp changes nothing.
  EXPECT_DOUBLE_EQ(b.Update(5, 0, At(1.0)), b.output());
  EXPECT_NEAR(b.integral(), 0.2, 1e-9);
}

TEST(PidTest, LongGapNeitherIntegratesNorDifferentiates) {
  PidGains g;
  g.ki = 1.0;
  g.kd = 1.0;
  g.derivative_filter_s = 0;
  g.max_dt_s = 1.0;
  Pid pid(g);
  pid.Update(0.5, 0, At(0));
  const double out = pid.Update(0.5, 0.4, At(10));
  EXPECT_DOUBLE_EQ(pid.integral(), 0);
  EXPECT_DOUBLE_EQ(out, 0);  // kp = 0, no integral, no derivative.
}

TEST(PidTest, BadGainsAreRefusedNamingTheField) {
  PidGains g;
  g.kd = -1;
  absl::Status s = ValidatePidGains(g);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("kd"), std::string::npos);
  g = PidGains();
  g.output_min = 1;
  g.output_max = 0;
  EXPECT_NE(ValidatePidGains(g).message().find("output_min"),
            std::string::npos);
}

TEST(ServoTest, MeasuresOffsetsAndSizeInTheDocumentedSigns) {
  const ServoErrors e = MeasureBox({0.6, 0.1, 0.8, 0.3});
  EXPECT_NEAR(e.horizontal, 0.4, 1e-9);  // Right of centre.
  EXPECT_NEAR(e.vertical, 0.6, 1e-9);    // Above centre.
  EXPECT_NEAR(e.size, 0.2, 1e-9);
}

ServoSettings ProportionalServo() {
  ServoSettings s;
  s.yaw.kp = 1;
  s.pitch.kp = 1;
  s.heave.kp = 0.5;
  s.speed.kp = 2;
  s.target_size = 0.3;
  s.lost_hold = absl::Seconds(1);
  s.lost_decay = absl::Seconds(2);
  return s;
}

TEST(ServoTest, TurnsTowardsTheDiverAndClosesDistance) {
  VisualServo servo(ProportionalServo());
  // A small diver right of and below the centre.
  servo.Observe(At(0), NormalizedBox{0.7, 0.6, 0.8, 0.8});
  const AquaCommand c = servo.Command(At(0));
  EXPECT_GT(c.yaw, 0);    // Turn right.
  EXPECT_LT(c.pitch, 0);  // Nose down.
  EXPECT_LT(c.heave, 0);  // Sink.
  EXPECT_GT(c.speed, 0);  // Too small: speed up.
  // Too big (too close): back off.
  servo.Observe(At(0.1), NormalizedBox{0.1, 0.1, 0.9, 0.9});
  EXPECT_LT(servo.Command(At(0.1)).speed, 0);
}

TEST(ServoTest, LostTargetHoldsThenDecaysToHover) {
  VisualServo servo(ProportionalServo());
  servo.Observe(At(0), NormalizedBox{0.7, 0.4, 0.8, 0.6});
  const double yaw = servo.Command(At(0)).yaw;
  ASSERT_GT(yaw, 0);
  servo.Observe(At(0.5), std::nullopt);
  EXPECT_DOUBLE_EQ(servo.Command(At(0.9)).yaw, yaw);         // Held.
  EXPECT_NEAR(servo.Command(At(2.0)).yaw, yaw * 0.5, 1e-9);  // Halfway.
  EXPECT_TRUE(servo.Command(At(3.5)).IsHover());
}

TEST(ServoTest, ReacquiringRestartsTheHistory) {
  ServoSettings s = ProportionalServo();
  s.yaw.ki = 1;
  s.yaw.kd = 1;
  s.yaw.derivative_filter_s = 0;
  VisualServo servo(s);
  for (int i = 0; i <= 20; ++i) {
    servo.Observe(At(i * 0.1), NormalizedBox{0.8, 0.4, 0.9, 0.6});
  }
  for (int i = 21; i <= 60; ++i) servo.Observe(At(i * 0.1), std::nullopt);
  // Seen again far on the other side: no derivative across the gap and no
  // integral left from before, just the proportional answer.
  servo.Observe(At(6.1), NormalizedBox{0.1, 0.4, 0.2, 0.6});
  EXPECT_NEAR(servo.Command(At(6.1)).yaw, -0.7, 1e-9);
}

PilotConfig TestConfig() {
  PilotConfig c = DefaultPilotConfig();
  c.mutable_servo()->mutable_watchdog()->set_seconds(1);
  c.mutable_servo()->mutable_watchdog()->set_nanos(0);
  c.mutable_servo()->set_max_command_rate(1.0);
  return c;
}

v1::FrameResult DiverAt(double x_min, double x_max, double t) {
  v1::FrameResult r;
  r.mutable_capture_time()->set_seconds(absl::ToUnixSeconds(At(t)));
  r.mutable_capture_time()->set_nanos(
      static_cast<int>(std::fmod(t, 1.0) * 1e9));
  v1::DiverDetection* d = r.add_divers();
  d->set_confidence(0.9f);
  d->set_track_id(1);
  d->mutable_normalized_box()->set_x_min(static_cast<float>(x_min));
  d->mutable_normalized_box()->set_x_max(static_cast<float>(x_max));
  d->mutable_normalized_box()->set_y_min(0.3f);
  d->mutable_normalized_box()->set_y_max(0.7f);
  return r;
}

TEST(ControllerTest, HoversUntilTheFirstResultAndWhenResultsStop) {
  auto c = Controller::Create(TestConfig(), nullptr);
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_TRUE((*c)->Tick(At(0)).IsHover());
  EXPECT_TRUE((*c)->watchdog_tripped());
  for (int i = 0; i < 40; ++i) {
    (*c)->OnResult(DiverAt(0.8, 0.95, i * 0.05), At(i * 0.05));
    (*c)->Tick(At(i * 0.05));
  }
  EXPECT_GT((*c)->Tick(At(2.0)).yaw, 0.5);
  // No result for more than the watchdog's 1 s: hover at once, not slewed.
  const AquaCommand tripped = (*c)->Tick(At(3.2));
  EXPECT_TRUE(tripped.IsHover());
  EXPECT_TRUE((*c)->watchdog_tripped());
}

TEST(ControllerTest, ADroppedLinkHoversAtOnceWithoutWaitingForTheWatchdog) {
  auto c = Controller::Create(TestConfig(), nullptr);
  ASSERT_TRUE(c.ok()) << c.status();
  for (int i = 0; i < 40; ++i) {
    (*c)->OnResult(DiverAt(0.8, 0.95, i * 0.05), At(i * 0.05));
    (*c)->Tick(At(i * 0.05));
  }
  EXPECT_GT((*c)->Tick(At(2.0)).yaw, 0.5);
  (*c)->OnLinkDropped();
  // 50 ms after the last result, well inside the watchdog's 1 s.
  EXPECT_TRUE((*c)->Tick(At(2.0 + 0.05)).IsHover());
  EXPECT_TRUE((*c)->watchdog_tripped());
  // The link back and a result in: following again.
  (*c)->OnResult(DiverAt(0.8, 0.95, 2.1), At(2.1));
  EXPECT_FALSE((*c)->Tick(At(2.1)).IsHover());
}

TEST(ControllerTest, CommandsChangeNoFasterThanTheSlewLimit) {
  auto c = Controller::Create(TestConfig(), nullptr);
  ASSERT_TRUE(c.ok()) << c.status();
  double last_yaw = 0;
  uint64_t last_sequence = 0;
  for (int i = 0; i < 40; ++i) {
    const double t = i * 0.05;
    // The diver jumps from far left to far right halfway.
    (*c)->OnResult(i < 20 ? DiverAt(0.0, 0.1, t) : DiverAt(0.9, 1.0, t), At(t));
    const AquaCommand cmd = (*c)->Tick(At(t));
    if (i > 0) {
      EXPECT_LE(std::abs(cmd.yaw - last_yaw), 1.0 * 0.05 + 1e-9);
    }
    EXPECT_EQ(cmd.sequence, last_sequence + 1);
    last_yaw = cmd.yaw;
    last_sequence = cmd.sequence;
  }
}

// A NaN in a server's box (a network's overflow) is not followed: it
// turned the PIDs' state to NaN, and with it every command after it, until
// the diver was lost and found again.
TEST(ControllerTest, ABoxThatIsNotANumberIsNotFollowed) {
  auto c = Controller::Create(TestConfig(), nullptr);
  ASSERT_TRUE(c.ok()) << c.status();
  for (int i = 0; i < 20; ++i) {
    const double t = i * 0.05;
    v1::FrameResult r = DiverAt(0.8, 0.95, t);
    if (i % 2 == 1) {
      r.mutable_divers(0)->mutable_normalized_box()->set_x_min(
          std::numeric_limits<float>::quiet_NaN());
    }
    (*c)->OnResult(r, At(t));
    const AquaCommand cmd = (*c)->Tick(At(t));
    for (double control : {cmd.roll, cmd.pitch, cmd.yaw, cmd.heave, cmd.speed})
      ASSERT_TRUE(std::isfinite(control)) << "frame " << i;
  }
  EXPECT_GT((*c)->Tick(At(1.0)).yaw, 0.3) << "the good frames still steer";
}

// Gains whose limits reach past the controls' range (accepted: a PID's
// limits are its own) never put a control past [-1, 1] on the wire.
TEST(ControllerTest, CommandsStayInsideTheControlsRange) {
  PilotConfig config = TestConfig();
  config.mutable_servo()->mutable_yaw()->set_kp(10);
  config.mutable_servo()->mutable_yaw()->set_output_max(3);
  config.mutable_servo()->set_max_command_rate(100);
  auto c = Controller::Create(config, nullptr);
  ASSERT_TRUE(c.ok()) << c.status();
  double most = 0;
  for (int i = 0; i < 40; ++i) {
    (*c)->OnResult(DiverAt(0.9, 1.0, i * 0.05), At(i * 0.05));
    most = std::max(most, (*c)->Tick(At(i * 0.05)).yaw);
  }
  EXPECT_DOUBLE_EQ(most, 1.0);
}

TEST(ControllerTest, FollowsTheTrackedDiverNotTheMostConfidentNewcomer) {
  auto c = Controller::Create(TestConfig(), nullptr);
  ASSERT_TRUE(c.ok()) << c.status();
  (*c)->OnResult(DiverAt(0.1, 0.2, 0), At(0));
  v1::FrameResult two = DiverAt(0.1, 0.2, 0.1);
  v1::DiverDetection* other = two.add_divers();
  *other = two.divers(0);
  other->set_track_id(2);
  other->set_confidence(0.99f);
  other->mutable_normalized_box()->set_x_min(0.8f);
  other->mutable_normalized_box()->set_x_max(0.9f);
  (*c)->OnResult(two, At(0.1));
  ASSERT_TRUE((*c)->followed().has_value());
  EXPECT_NEAR((*c)->followed()->x_min, 0.1, 1e-6);
}

// A diver far away and centred: the servo wants forward speed.
v1::FrameResult FarDiver(double t) {
  v1::FrameResult r = DiverAt(0.45, 0.55, t);
  r.mutable_divers(0)->mutable_normalized_box()->set_y_min(0.45f);
  r.mutable_divers(0)->mutable_normalized_box()->set_y_max(0.55f);
  return r;
}

// Feeds `c` a far-diver result and a tick every 50 ms for `seconds`, step
// i's result shaped by `shape(i, result)`; returns the forward speed at
// each whole second.
std::map<int, double> SpeedEachSecond(
    Controller& c, int seconds,
    absl::FunctionRef<void(int, v1::FrameResult&)> shape) {
  std::map<int, double> speed_at;
  for (int i = 0; i <= seconds * 20; ++i) {
    const double t = i * 0.05;
    v1::FrameResult r = FarDiver(t);
    shape(i, r);
    c.OnResult(r, At(t));
    const double speed = c.Tick(At(t)).speed;
    if (i % 20 == 0) speed_at[i / 20] = speed;
  }
  return speed_at;
}

// Forward speed after 2 s of far-diver results, each with `extra` (hands,
// decoder state) merged in.
double SpeedAfterTwoSeconds(const v1::FrameResult& extra) {
  auto c = Controller::Create(TestConfig(), nullptr);
  EXPECT_TRUE(c.ok()) << c.status();
  return SpeedEachSecond(
      **c, 2, [&extra](int, v1::FrameResult& r) { r.MergeFrom(extra); })[2];
}

TEST(ControllerTest, HoldsItsDistanceOnlyWhileTheDiverSigns) {
  ASSERT_TRUE(TestConfig().servo().hold_distance_while_signing());
  EXPECT_GT(SpeedAfterTwoSeconds(v1::FrameResult()), 0.5);
  // Hands alone, as the recognizer reports them on a swimming diver: the
  // robot keeps up.
  v1::FrameResult hands;
  hands.add_hands()->set_confidence(0.4f);
  hands.add_hands()->set_confidence(0.3f);
  hands.mutable_decoder()->mutable_held_token()->set_name("FOLLOW");
  hands.mutable_decoder()->set_held_token_valid(false);
  EXPECT_GT(SpeedAfterTwoSeconds(hands), 0.5);
  // A token the decoder can take, or a half-signed instruction: it stops.
  v1::FrameResult held;
  held.mutable_decoder()->mutable_held_token()->set_name("STOP");
  held.mutable_decoder()->set_held_token_valid(true);
  EXPECT_EQ(SpeedAfterTwoSeconds(held), 0);
  v1::FrameResult half_signed;
  half_signed.mutable_decoder()->add_accepted_tokens()->set_name("STOP");
  EXPECT_EQ(SpeedAfterTwoSeconds(half_signed), 0);
}

TEST(ControllerTest, AHalfSignedInstructionHoldsTheDistanceOnlyAWhile) {
  ASSERT_EQ(TestConfig().servo().signing_pause().seconds(), 5);
  auto c = Controller::Create(TestConfig(), nullptr);
  ASSERT_TRUE(c.ok()) << c.status();
  // STOP held for 1 s, then accepted; the diver swims on without another
  // token, as after a swimmer's hands were read as one, but for a pair held
  // for one frame at 7 s; at 10 s a second token is accepted.
  std::map<int, double> speed_at =
      SpeedEachSecond(**c, 13, [](int i, v1::FrameResult& r) {
        v1::DecoderState* d = r.mutable_decoder();
        if (i < 20) {
          d->mutable_held_token()->set_name("STOP");
          d->set_held_token_valid(true);
        } else {
          d->add_accepted_tokens()->set_name("STOP");
          if (i >= 200) d->add_accepted_tokens()->set_name("HOVER");
        }
        if (i == 140) {
          d->mutable_held_token()->set_name("PARAM");
          d->set_held_token_valid(true);
        }
      });
  EXPECT_EQ(speed_at[4], 0);
  // Past the 5 s pause after STOP was accepted at 1 s: followed again. The
  // pair held for a frame stopped the robot for that frame, no longer.
  EXPECT_GT(speed_at[9], 0.5);
  // A second token: the diver is signing again.
  EXPECT_EQ(speed_at[13], 0);
  EXPECT_TRUE((*c)->diver_signing());
}

// A stray CONTD abandoned on the frame that takes STOP leaves the count of
// accepted tokens at one: the event still says a token was just taken.
TEST(ControllerTest, ATokenTakenAsAPartialIsAbandonedRestartsThePause) {
  auto c = Controller::Create(TestConfig(), nullptr);
  ASSERT_TRUE(c.ok()) << c.status();
  std::map<int, double> speed_at =
      SpeedEachSecond(**c, 9, [](int i, v1::FrameResult& r) {
        r.mutable_decoder()->add_accepted_tokens()->set_name(i < 140 ? "CONTD"
                                                                     : "STOP");
        if (i == 140) {
          r.add_events()->set_kind(v1::DecoderEvent::INSTRUCTION_ABANDONED);
          r.add_events()->set_kind(v1::DecoderEvent::TOKEN_ACCEPTED);
        }
      });
  EXPECT_EQ(speed_at[4], 0);
  EXPECT_GT(speed_at[7], 0.5);
  EXPECT_EQ(speed_at[9], 0);
}

TEST(ControllerTest, RefusesAConfigThatCannotWorkNamingTheField) {
  PilotConfig bad = TestConfig();
  bad.mutable_servo()->set_target_size(0);
  auto c = Controller::Create(bad, nullptr);
  EXPECT_EQ(c.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(c.status().message().find("target_size"), std::string::npos);
  bad = TestConfig();
  bad.mutable_behaviours()->set_default_task("DANCE");
  EXPECT_NE(
      Controller::Create(bad, nullptr).status().message().find("default_task"),
      std::string::npos);
  bad = TestConfig();
  bad.mutable_servo()->mutable_signing_pause()->set_seconds(0);
  EXPECT_NE(
      Controller::Create(bad, nullptr).status().message().find("signing_pause"),
      std::string::npos);
}

}  // namespace
}  // namespace diverlink::pilot
