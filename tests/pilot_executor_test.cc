// SPDX-License-Identifier: Apache-2.0
//
// Instruction semantics of the pilot (client/pilot/executor.h) on the six
// test instructions of gestures.md, shaped as the server emits them, and on
// what must be refused.

#include <string>
#include <vector>

#include "absl/time/time.h"
#include "client/pilot/config.h"
#include "client/pilot/controller.h"
#include "client/pilot/executor.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace diverlink::pilot {
namespace {

const absl::Time kT0 = absl::FromUnixSeconds(5000);
absl::Time At(double s) { return kT0 + absl::Seconds(s); }

struct ClauseSpec {
  std::string task;
  int duration_s = -1;
  int program = -1;
  int parameter = -1;
  std::string action = "";
};

v1::Instruction Make(uint64_t id, const std::string& kind,
                     const std::vector<ClauseSpec>& clauses,
                     const std::string& text) {
  v1::Instruction in;
  in.set_instruction_id(id);
  in.set_kind(kind);
  in.set_text(text);
  for (const ClauseSpec& c : clauses) {
    v1::Clause* out = in.add_clauses();
    out->set_task(c.task);
    if (c.duration_s >= 0) out->mutable_duration()->set_seconds(c.duration_s);
    if (c.program >= 0) out->set_program(c.program);
    if (c.parameter >= 0) out->set_parameter(c.parameter);
    out->set_action(c.action);
  }
  return in;
}

class Recorder : public InstructionExecutor::Listener {
 public:
  void OnInstruction(absl::Time, const v1::Instruction& in,
                     const absl::Status& outcome) override {
    instructions.push_back(in.text() + (outcome.ok() ? "" : " refused"));
  }
  void OnActivity(absl::Time t, const Activity& a) override {
    activities.push_back(absl::ToDoubleSeconds(t - kT0) >= 0
                             ? a.description
                             : "start: " + a.description);
  }
  void OnParameter(absl::Time, int number, const std::string& setting,
                   double value) override {
    parameters.push_back(setting + "=" + std::to_string(value) + " #" +
                         std::to_string(number));
  }
  std::vector<std::string> instructions, activities, parameters;
};

class ExecutorTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const PilotConfig config = DefaultPilotConfig();
    parameters_ = std::make_unique<Parameters>(TunableSettings(config));
    ASSERT_TRUE(
        parameters_
            ->Bind({config.parameter().begin(), config.parameter().end()})
            .ok());
    auto e = InstructionExecutor::Create(
        {config.program().begin(), config.program().end()}, FOLLOW,
        parameters_.get(), &recorder_);
    ASSERT_TRUE(e.ok()) << e.status();
    executor_.emplace(std::move(*e));
  }

  Activity ActivityAt(double s) { return executor_->At(At(s)); }

  Recorder recorder_;
  std::unique_ptr<Parameters> parameters_;
  std::optional<InstructionExecutor> executor_;
};

TEST_F(ExecutorTest, StopHoverFiftySecondsThenBackToFollowing) {
  EXPECT_EQ(ActivityAt(0).task, FOLLOW);
  ASSERT_TRUE(
      executor_
          ->Execute(Make(1, "STOP", {{"HOVER", 50}}, "STOP HOVER 50s GO"),
                    At(10))
          .ok());
  EXPECT_EQ(ActivityAt(10).task, HOVER);
  EXPECT_EQ(ActivityAt(10).instruction_id, 1u);
  EXPECT_EQ(ActivityAt(59.9).task, HOVER);
  EXPECT_EQ(ActivityAt(60).task, FOLLOW);
  EXPECT_EQ(ActivityAt(60).instruction_id, 0u);
  EXPECT_THAT(recorder_.activities,
              ::testing::ElementsAre("default: FOLLOW", "HOVER for 50s",
                                     "default: FOLLOW"));
}

TEST_F(ExecutorTest, ContdSnapshotsForTwentySecondsKeepTheRunningTask) {
  ASSERT_TRUE(
      executor_->Execute(Make(1, "STOP", {{"LEFT"}}, "STOP LEFT GO"), At(0))
          .ok());
  ASSERT_TRUE(
      executor_
          ->Execute(Make(2, "CONTD", {{"SNAP", 20}}, "CONTD SNAP 20s GO"),
                    At(5))
          .ok());
  Activity a = ActivityAt(6);
  EXPECT_EQ(a.task, LEFT);
  EXPECT_TRUE(a.snapshots);
  EXPECT_TRUE(ActivityAt(24.9).snapshots);
  a = ActivityAt(25);
  EXPECT_EQ(a.task, LEFT);
  EXPECT_FALSE(a.snapshots);
}

TEST_F(ExecutorTest, ContdSnapWithoutDurationLastsAsLongAsTheRunningTask) {
  ASSERT_TRUE(
      executor_->Execute(Make(1, "STOP", {{"UP", 10}}, "STOP UP 10s GO"), At(0))
          .ok());
  ASSERT_TRUE(
      executor_->Execute(Make(2, "CONTD", {{"SNAP"}}, "CONTD SNAP GO"), At(2))
          .ok());
  EXPECT_TRUE(ActivityAt(3).snapshots);
  EXPECT_EQ(ActivityAt(3).task, UP);
  EXPECT_FALSE(ActivityAt(10).snapshots);  // STOP UP 10s ended.
  EXPECT_EQ(ActivityAt(10).task, FOLLOW);
}

TEST_F(ExecutorTest, ContdDecreasesParameterThreeWithinItsBounds) {
  const double before = parameters_->Get("heave_command");
  ASSERT_TRUE(executor_
                  ->Execute(Make(1, "CONTD", {{"PARAM", -1, -1, 3, "DECREASE"}},
                                 "CONTD PARAM 3 DECREASE GO"),
                            At(0))
                  .ok());
  EXPECT_NEAR(parameters_->Get("heave_command"), before - 0.1, 1e-9);
  EXPECT_EQ(ActivityAt(1).task, FOLLOW);  // The task goes on.
  for (int i = 0; i < 20; ++i) {
    ASSERT_TRUE(executor_
                    ->Execute(Make(2 + i, "CONTD",
                                   {{"PARAM", -1, -1, 3, "DECREASE"}}, "d"),
                              At(1 + i))
                    .ok());
  }
  EXPECT_NEAR(parameters_->Get("heave_command"), 0.1, 1e-9);  // Its min.
  ASSERT_TRUE(executor_
                  ->Execute(Make(30, "CONTD", {{"PARAM", -1, -1, 3, "DEFAULT"}},
                                 "CONTD PARAM 3 DEFAULT GO"),
                            At(30))
                  .ok());
  EXPECT_NEAR(parameters_->Get("heave_command"), before, 1e-9);
}

TEST_F(ExecutorTest, ExecRunsTheProgramsStepsInOrder) {
  // Program 1 (config/pilot.textproto): LEFT 9 s, RIGHT 18 s, LEFT 9 s.
  ASSERT_TRUE(
      executor_
          ->Execute(Make(1, "STOP", {{"EXEC", -1, 1}}, "STOP EXEC 1 GO"), At(0))
          .ok());
  EXPECT_EQ(ActivityAt(1).task, LEFT);
  EXPECT_EQ(ActivityAt(10).task, RIGHT);
  EXPECT_THAT(ActivityAt(10).description,
              ::testing::HasSubstr("EXEC 1 (look-around) step 2/3"));
  EXPECT_EQ(ActivityAt(28).task, LEFT);
  EXPECT_EQ(ActivityAt(36).task, FOLLOW);
}

TEST_F(ExecutorTest, ExecWithSnapSnapsWhileTheProgramRuns) {
  ASSERT_TRUE(executor_
                  ->Execute(Make(1, "STOP", {{"EXEC", -1, 2}, {"SNAP"}},
                                 "STOP EXEC 2 AND SNAP GO"),
                            At(0))
                  .ok());
  // Program 2: FORWARD 20 s, HOVER 5 s, FORWARD 20 s.
  EXPECT_EQ(ActivityAt(1).task, FORWARD);
  EXPECT_TRUE(ActivityAt(1).snapshots);
  EXPECT_EQ(ActivityAt(22).task, HOVER);
  EXPECT_TRUE(ActivityAt(22).snapshots);
  EXPECT_TRUE(ActivityAt(44).snapshots);
  EXPECT_FALSE(ActivityAt(46).snapshots);
  EXPECT_EQ(ActivityAt(46).task, FOLLOW);
}

TEST_F(ExecutorTest, SnapFiftySecondsThenFollow) {
  ASSERT_TRUE(executor_
                  ->Execute(Make(1, "STOP", {{"SNAP", 50}, {"FOLLOW"}},
                                 "STOP SNAP 50s AND FOLLOW GO"),
                            At(0))
                  .ok());
  Activity a = ActivityAt(1);
  EXPECT_EQ(a.task, HOVER);  // The program was stopped.
  EXPECT_TRUE(a.snapshots);
  a = ActivityAt(51);
  EXPECT_EQ(a.task, FOLLOW);
  EXPECT_FALSE(a.snapshots);
  EXPECT_EQ(a.instruction_id, 1u);  // Open-ended: the instruction still runs.
}

// gestures.md: a SNAP without a duration turns snapshots on for the rest
// of the instruction. First in it, it became an open-ended hover of its
// own, so the robot hovered for ever and the clauses after it never ran.
TEST_F(ExecutorTest, SnapFirstThenATaskSnapsWhileTheTaskRuns) {
  ASSERT_TRUE(executor_
                  ->Execute(Make(1, "STOP", {{"SNAP"}, {"LEFT", 30}},
                                 "STOP SNAP AND LEFT 30s GO"),
                            At(0))
                  .ok());
  Activity a = ActivityAt(1);
  EXPECT_EQ(a.task, LEFT);
  EXPECT_TRUE(a.snapshots);
  EXPECT_EQ(a.description, "SNAP + LEFT for 30s");
  a = ActivityAt(31);  // The instruction is over: snapshots with it.
  EXPECT_EQ(a.task, FOLLOW);
  EXPECT_FALSE(a.snapshots);
  EXPECT_EQ(a.instruction_id, 0u);
  // Alone, it still hovers and snaps until the next instruction.
  ASSERT_TRUE(
      executor_->Execute(Make(2, "STOP", {{"SNAP"}}, "STOP SNAP GO"), At(40))
          .ok());
  a = ActivityAt(100);
  EXPECT_EQ(a.task, HOVER);
  EXPECT_TRUE(a.snapshots);
}

// The grammar lets CONTD join a task (CONTD PARAM 0 INCREASE AND LEFT 1),
// but CONTD keeps the running program: the task was silently dropped after
// the parameter changed. The whole instruction is refused instead.
TEST_F(ExecutorTest, ContdWithATaskIsRefusedWhole) {
  const double target = parameters_->Get("target_size");
  for (const ClauseSpec& task :
       {ClauseSpec{"LEFT", 10}, ClauseSpec{"EXEC", -1, 1}}) {
    absl::Status s = executor_->Execute(
        Make(1, "CONTD", {{"PARAM", -1, -1, 0, "INCREASE"}, task}, "contd"),
        At(0));
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << task.task;
    EXPECT_THAT(std::string(s.message()),
                ::testing::HasSubstr("CONTD continues the running program"));
  }
  EXPECT_DOUBLE_EQ(parameters_->Get("target_size"), target);
  EXPECT_EQ(ActivityAt(1).task, FOLLOW);
}

TEST_F(ExecutorTest, ANewStopReplacesTheRunningInstruction) {
  ASSERT_TRUE(
      executor_
          ->Execute(Make(1, "STOP", {{"EXEC", -1, 2}, {"SNAP"}}, "a"), At(0))
          .ok());
  ASSERT_TRUE(
      executor_->Execute(Make(2, "STOP", {{"UP", 10}}, "STOP UP 10s GO"), At(3))
          .ok());
  Activity a = ActivityAt(4);
  EXPECT_EQ(a.task, UP);
  EXPECT_FALSE(a.snapshots);
  EXPECT_EQ(ActivityAt(14).task, FOLLOW);
}

TEST_F(ExecutorTest, RefusesWhatItCannotRunWholeAndKeepsGoing) {
  ASSERT_TRUE(
      executor_->Execute(Make(1, "STOP", {{"DOWN"}}, "STOP DOWN GO"), At(0))
          .ok());
  const double target = parameters_->Get("target_size");
  // Program 5 does not exist: nothing of the instruction runs, not even its
  // parameter change.
  absl::Status s = executor_->Execute(
      Make(2, "CONTD", {{"PARAM", -1, -1, 0, "INCREASE"}, {"EXEC", -1, 5}},
           "bad"),
      At(1));
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(s.message()), ::testing::HasSubstr("EXEC 5"));
  EXPECT_DOUBLE_EQ(parameters_->Get("target_size"), target);
  EXPECT_EQ(ActivityAt(2).task, DOWN);
  EXPECT_EQ(executor_->Execute(Make(3, "MENU", {}, "MENU 3"), At(3)).code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(
      executor_
          ->Execute(Make(4, "CONTD", {{"PARAM", -1, -1, 9, "INCREASE"}}, "p9"),
                    At(4))
          .code(),
      absl::StatusCode::kInvalidArgument);
  // An unknown action refuses the whole instruction, its valid PARAM too.
  EXPECT_EQ(executor_
                ->Execute(Make(5, "CONTD",
                               {{"PARAM", -1, -1, 0, "INCREASE"},
                                {"PARAM", -1, -1, 1, "DOUBLE"}},
                               "double"),
                          At(5))
                .code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_DOUBLE_EQ(parameters_->Get("target_size"), target);
  EXPECT_THAT(
      recorder_.instructions,
      ::testing::ElementsAre("STOP DOWN GO", "bad refused", "MENU 3 refused",
                             "p9 refused", "double refused"));
}

TEST(ParametersTest, BindingRefusesBadTablesNamingTheEntry) {
  Parameters p({{"target_size", 0.3}});
  Parameter bad;
  bad.set_number(0);
  bad.set_setting("warp_drive");
  bad.set_step(1);
  bad.set_max(1);
  EXPECT_THAT(std::string(p.Bind({bad}).message()),
              ::testing::HasSubstr("warp_drive"));
  bad.set_setting("target_size");
  bad.set_min(0.4);  // The default 0.3 lies below it.
  EXPECT_THAT(std::string(p.Bind({bad}).message()),
              ::testing::HasSubstr("outside"));
}

TEST(ControllerInstructionTest, ParamChangesTheServosSetPoint) {
  PilotConfig config = DefaultPilotConfig();
  auto c = Controller::Create(config, nullptr);
  ASSERT_TRUE(c.ok()) << c.status();
  v1::FrameResult r;
  *r.mutable_instruction() =
      Make(1, "CONTD", {{"PARAM", -1, -1, 0, "INCREASE"}}, "up");
  (*c)->OnResult(r, At(0));
  EXPECT_NEAR((*c)->servo().settings().target_size,
              config.servo().target_size() + 0.05, 1e-9);
  // The same instruction again (a reconnect replaying it) is not re-run.
  (*c)->OnResult(r, At(1));
  EXPECT_NEAR((*c)->servo().settings().target_size,
              config.servo().target_size() + 0.05, 1e-9);
}

}  // namespace
}  // namespace diverlink::pilot
