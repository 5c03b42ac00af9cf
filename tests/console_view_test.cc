// SPDX-License-Identifier: Apache-2.0
//
// The console's view of a watched session (client/console/view.h): what an
// operator must see, within an 80x24 terminal.

#include <string>

#include "absl/strings/str_join.h"
#include "client/console/view.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace diverlink::console {
namespace {

using ::testing::HasSubstr;

v1::Session Session() {
  v1::Session s;
  s.set_session_id("aqua-1");
  s.mutable_robot()->set_robot_id("aqua-3");
  s.set_state(v1::Session::ATTACHED);
  s.mutable_pipelines()->set_diver_detector(v1::DIVER_DETECTOR_CNN);
  return s;
}

v1::FrameResult Signing(uint64_t sequence) {
  v1::FrameResult r;
  r.set_sequence(sequence);
  v1::DiverDetection* d = r.add_divers();
  d->set_track_id(4);
  d->set_source(v1::DETECTION_SOURCE_CNN);
  d->set_confidence(0.91f);
  d->mutable_box()->set_x_min(100);
  d->mutable_box()->set_x_max(300);
  d->mutable_box()->set_y_min(50);
  d->mutable_box()->set_y_max(400);
  for (v1::HandSide side : {v1::HAND_SIDE_LEFT, v1::HAND_SIDE_RIGHT}) {
    v1::HandDetection* h = r.add_hands();
    h->set_side(side);
    h->set_gesture(v1::GESTURE_FIVE);
    h->set_confidence(0.8f);
  }
  r.mutable_observed_token()->set_left(v1::GESTURE_FIVE);
  r.mutable_observed_token()->set_right(v1::GESTURE_FIVE);
  v1::DecoderState* dec = r.mutable_decoder();
  dec->set_state("SWITCH");
  v1::InstructionToken* stop = dec->add_accepted_tokens();
  stop->set_name("STOP");
  stop->set_value(-1);
  dec->mutable_held_token()->set_name("HOVER");
  dec->mutable_held_token()->set_value(-1);
  dec->set_held_frames(1);
  dec->set_hold_frames(2);
  dec->set_held_token_valid(true);
  return r;
}

TEST(SessionViewTest, TheScreenShowsDiverHandsDecoderAndInstructions) {
  SessionView view;
  view.OnSession(Session());
  view.OnResult(Signing(41), 0);
  v1::FrameResult done = Signing(42);
  done.mutable_instruction()->set_text("STOP HOVER 50s GO");
  done.mutable_instruction()->mutable_complete_time()->set_seconds(3661);
  view.OnResult(done, 3);
  const std::string screen = absl::StrJoin(view.Screen(80, 24), "\n");
  EXPECT_THAT(screen, HasSubstr("aqua-1"));
  EXPECT_THAT(screen, HasSubstr("robot aqua-3"));
  EXPECT_THAT(screen, HasSubstr("detector CNN"));
  EXPECT_THAT(screen, HasSubstr("track 4 cnn 0.91 box 100,50-300,400"));
  EXPECT_THAT(screen, HasSubstr("L five 0.80, R five 0.80"));
  EXPECT_THAT(screen, HasSubstr("decoder  SWITCH  STOP"));
  EXPECT_THAT(screen, HasSubstr("holding  HOVER [##########..........] 1/2"));
  EXPECT_THAT(screen, HasSubstr("01:01:01  STOP HOVER 50s GO"));
  EXPECT_THAT(screen, HasSubstr("dropped 3"));
}

TEST(SessionViewTest, EveryScreenFitsTheTerminalKeepingTheNewestInstructions) {
  SessionView view;
  view.OnSession(Session());
  for (int i = 0; i < 12; ++i) {
    v1::FrameResult r = Signing(static_cast<uint64_t>(i + 1));
    r.mutable_instruction()->set_text("STOP EXEC " + std::to_string(i) + " GO");
    r.mutable_status()->set_code(i == 11 ? 3 : 0);
    r.mutable_status()->set_message(std::string(200, 'x'));
    view.OnResult(r, 0);
  }
  for (auto [w, h] : {std::pair{80, 24}, {40, 12}, {80, 5}}) {
    const std::vector<std::string> lines = view.Screen(w, h);
    EXPECT_LE(static_cast<int>(lines.size()), h);
    for (const std::string& l : lines) {
      EXPECT_LE(static_cast<int>(l.size()), w) << l;
    }
  }
  const std::string screen = absl::StrJoin(view.Screen(80, 24), "\n");
  EXPECT_THAT(screen, HasSubstr("STOP EXEC 11 GO"));
  EXPECT_THAT(screen, ::testing::Not(HasSubstr("STOP EXEC 2 GO")));
  EXPECT_THAT(screen, HasSubstr("error    frame 12"));
}

TEST(SessionViewTest, OneLinePerResultForPipes) {
  SessionView view;
  view.OnSession(Session());
  v1::FrameResult r = Signing(7);
  r.mutable_instruction()->set_text("STOP HOVER 50s GO");
  view.OnResult(r, 0);
  EXPECT_EQ(view.Line(),
            "aqua-1 frame 7 | track 4 cnn 0.91 box 100,50-300,400 | L five "
            "0.80, R five 0.80 | {five,five} | SWITCH holding HOVER 1/2 | "
            "INSTRUCTION STOP HOVER 50s GO");
}

TEST(ProgressBarTest, FillsInProportionAndNeverOverflows) {
  EXPECT_EQ(ProgressBar(0, 10, 10), "[..........] 0/10");
  EXPECT_EQ(ProgressBar(5, 10, 10), "[#####.....] 5/10");
  EXPECT_EQ(ProgressBar(12, 10, 4), "[####] 12/10");
  EXPECT_EQ(ProgressBar(1, 0, 4), "[....] 1/0");
}

}  // namespace
}  // namespace diverlink::console
