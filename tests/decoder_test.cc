// SPDX-License-Identifier: Apache-2.0
//
// The decoder against the six test instructions of gestures.md and every
// robustness rule: hold threshold, flicker, off-grammar tokens, release,
// timeout, reset.

#include "fsm/decoder.h"

#include <cstdlib>
#include <fstream>
#include <map>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "absl/strings/str_split.h"
#include "fsm/builtin_grammars.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace diverlink::fsm {
namespace {

using ::testing::ElementsAre;
using ::testing::IsEmpty;
using G = Gesture;

constexpr GesturePair P(G l, G r) { return {l, r}; }

std::shared_ptr<const Grammar> DefaultGrammar() {
  auto g = LoadBuiltinGrammar("default");
  EXPECT_TRUE(g.ok()) << g.status();
  return *g;
}

// Feeds frames at 10 fps and records what the decoder emits.
class Driver {
 public:
  explicit Driver(std::shared_ptr<const Grammar> g, int hold = 10)
      : decoder_(std::move(g), DecoderOptions{.hold_frames = hold}) {}

  void Frame(std::optional<GesturePair> obs) {
    Step step = decoder_.Observe(obs, now_);
    now_ += absl::Milliseconds(100);
    for (int i = 0; i < step.event_count; ++i)
      events.push_back(step.events[i].kind);
    if (step.emitted) instructions.push_back(step.emitted->Text());
    if (!step.abandoned_text.empty()) abandoned.push_back(step.abandoned_text);
    last_emitted =
        step.emitted ? std::optional<Instruction>(*step.emitted) : last_emitted;
  }
  void Hold(GesturePair p, int frames) {
    for (int i = 0; i < frames; ++i) Frame(p);
  }
  void Nothing(int frames) {
    for (int i = 0; i < frames; ++i) Frame(std::nullopt);
  }
  void Sign(const std::vector<GesturePair>& tokens, int hold) {
    for (const GesturePair& p : tokens) {
      Hold(p, hold);
      Nothing(2);
    }
  }
  void Wait(absl::Duration d) { now_ += d; }

  Decoder decoder_;
  absl::Time now_ = absl::FromUnixSeconds(1'000'000);
  std::vector<EventKind> events;
  std::vector<std::string> instructions;
  std::vector<std::string> abandoned;
  std::optional<Instruction> last_emitted;
};

struct TestInstruction {
  std::vector<GesturePair> tokens;
  std::string text;
};

// The paper's six test instructions (gestures.md), with their text forms.
std::vector<TestInstruction> SixInstructions() {
  return {
      {{P(G::kZero, G::kZero), P(G::kFive, G::kFive), P(G::kOk, G::kFive),
        P(G::kOk, G::kOk)},
       "STOP HOVER 50s GO"},
      {{P(G::kPic, G::kZero), P(G::kPic, G::kPic), P(G::kOk, G::kTwo),
        P(G::kOk, G::kOk)},
       "CONTD SNAP 20s GO"},
      {{P(G::kPic, G::kZero), P(G::kThree, G::kPic), P(G::kLeft, G::kPic),
        P(G::kOk, G::kOk)},
       "CONTD PARAM 3 DECREASE GO"},
      {{P(G::kZero, G::kZero), P(G::kPic, G::kTwo), P(G::kOk, G::kOne),
        P(G::kOk, G::kOk)},
       "STOP EXEC 1 GO"},
      {{P(G::kZero, G::kZero), P(G::kPic, G::kTwo), P(G::kOk, G::kTwo),
        P(G::kPic, G::kOk), P(G::kPic, G::kPic), P(G::kOk, G::kOk)},
       "STOP EXEC 2 AND SNAP GO"},
      {{P(G::kZero, G::kZero), P(G::kPic, G::kPic), P(G::kOk, G::kFive),
        P(G::kPic, G::kOk), P(G::kFive, G::kOne), P(G::kOk, G::kOk)},
       "STOP SNAP 50s AND FOLLOW GO"},
  };
}

TEST(DecoderTest, SixTestInstructionsDecodeToTheirText) {
  for (const TestInstruction& ti : SixInstructions()) {
    Driver d(DefaultGrammar());
    d.Sign(ti.tokens, 10);
    EXPECT_THAT(d.instructions, ElementsAre(ti.text));
    EXPECT_EQ(d.decoder_.state(), d.decoder_.grammar().start_state());
  }
}

TEST(DecoderTest, SixTestInstructionsHaveTheirStructure) {
  auto six = SixInstructions();
  auto decode = [](const TestInstruction& ti) {
    Driver d(DefaultGrammar());
    d.Sign(ti.tokens, 10);
    EXPECT_TRUE(d.last_emitted.has_value()) << ti.text;
    return d.last_emitted.value_or(Instruction());
  };
  Instruction hover = decode(six[0]);
  EXPECT_EQ(hover.kind, "STOP");
  ASSERT_EQ(hover.clauses.size(), 1u);
  EXPECT_EQ(hover.clauses[0].task, "HOVER");
  EXPECT_EQ(hover.clauses[0].duration, absl::Seconds(50));
  EXPECT_EQ(hover.end_token, "GO");
  EXPECT_EQ(hover.tokens.size(), 4u);
  EXPECT_EQ(hover.id, 1u);

  Instruction param = decode(six[2]);
  EXPECT_EQ(param.kind, "CONTD");
  ASSERT_EQ(param.clauses.size(), 1u);
  EXPECT_EQ(param.clauses[0].task, "PARAM");
  EXPECT_EQ(param.clauses[0].parameter, 3);
  EXPECT_EQ(param.clauses[0].action, "DECREASE");
  EXPECT_FALSE(param.clauses[0].duration.has_value());

  Instruction exec = decode(six[3]);
  ASSERT_EQ(exec.clauses.size(), 1u);
  EXPECT_EQ(exec.clauses[0].task, "EXEC");
  EXPECT_EQ(exec.clauses[0].program, 1);

  Instruction snap_follow = decode(six[5]);
  ASSERT_EQ(snap_follow.clauses.size(), 2u);
  EXPECT_EQ(snap_follow.clauses[0].task, "SNAP");
  EXPECT_EQ(snap_follow.clauses[0].duration, absl::Seconds(50));
  EXPECT_EQ(snap_follow.clauses[1].task, "FOLLOW");
  EXPECT_FALSE(snap_follow.clauses[1].duration.has_value());
}

TEST(DecoderTest, InstructionsAreNumberedInOrder) {
  Driver d(DefaultGrammar());
  for (const TestInstruction& ti : SixInstructions()) d.Sign(ti.tokens, 10);
  ASSERT_EQ(d.instructions.size(), 6u);
  EXPECT_EQ(d.last_emitted->id, 6u);
  EXPECT_EQ(d.decoder_.instructions_emitted(), 6u);
}

TEST(DecoderTest, HoldOneFrameShortAcceptsNothing) {
  for (int hold : {1, 2, 10}) {
    Driver d(DefaultGrammar(), hold);
    if (hold > 1) {
      d.Sign(SixInstructions()[0].tokens, hold - 1);
      EXPECT_THAT(d.events, IsEmpty()) << "hold " << hold;
      EXPECT_TRUE(d.decoder_.accepted_tokens().empty());
    }
    Driver exact(DefaultGrammar(), hold);
    exact.Sign(SixInstructions()[0].tokens, hold);
    EXPECT_THAT(exact.instructions, ElementsAre("STOP HOVER 50s GO"))
        << "hold " << hold;
  }
}

TEST(DecoderTest, TokenIsAcceptedOnItsNthFrame) {
  Driver d(DefaultGrammar(), 10);
  d.Hold(P(G::kZero, G::kZero), 9);
  EXPECT_EQ(d.decoder_.held_frames(), 9);
  EXPECT_TRUE(d.decoder_.held_token_valid());
  EXPECT_TRUE(d.decoder_.accepted_tokens().empty());
  d.Hold(P(G::kZero, G::kZero), 1);
  EXPECT_THAT(d.events, ElementsAre(EventKind::kTokenAccepted));
  EXPECT_EQ(d.decoder_.grammar().state_name(d.decoder_.state()), "SWITCH");
  EXPECT_EQ(d.decoder_.PartialText(), "STOP");
}

// Random frames of 1..N-1 between the held tokens (transition frames, wrong
// classifications, lost hands) never change what is decoded.
TEST(DecoderTest, FlickerShorterThanHoldNeverChangesTheOutcome) {
  std::mt19937 rng(20261212);
  for (int hold : {2, 3, 10}) {
    std::uniform_int_distribution<int> flicker_len(1, hold - 1);
    std::uniform_int_distribution<int> gesture(0, kGestureCount);  // 10 = none
    for (int trial = 0; trial < 200; ++trial) {
      for (const TestInstruction& ti : SixInstructions()) {
        Driver d(DefaultGrammar(), hold);
        for (const GesturePair& p : ti.tokens) {
          const int n = flicker_len(rng);
          for (int i = 0; i < n; ++i) {
            const int l = gesture(rng), r = gesture(rng);
            if (l == kGestureCount || r == kGestureCount) {
              d.Frame(std::nullopt);
            } else {
              d.Frame(P(static_cast<G>(l), static_cast<G>(r)));
            }
          }
          d.Hold(p, hold);
        }
        ASSERT_THAT(d.instructions, ElementsAre(ti.text))
            << "hold " << hold << " trial " << trial;
      }
    }
  }
}

TEST(DecoderTest, OffGrammarTokenIsIgnoredAndKeepsTheInstruction) {
  Driver d(DefaultGrammar(), 10);
  d.Sign({P(G::kZero, G::kZero)}, 10);
  // GO right after STOP has no transition; {3,3} is no token at all.
  d.Hold(P(G::kOk, G::kOk), 25);
  d.Hold(P(G::kThree, G::kThree), 25);
  EXPECT_THAT(d.events,
              ElementsAre(EventKind::kTokenAccepted, EventKind::kTokenIgnored));
  EXPECT_EQ(d.decoder_.PartialText(), "STOP");
  d.Sign({P(G::kFive, G::kFive), P(G::kOk, G::kOk)}, 10);
  EXPECT_THAT(d.instructions, ElementsAre("STOP HOVER GO"));
}

TEST(DecoderTest, LongHoldAcceptsOnceAndReleaseAllowsAgain) {
  auto g = Grammar::Parse(R"pb(
                            name: "count"
                            start: "S"
                            token { name: "X" left: ONE right: ONE }
                            token { name: "END" left: OK right: OK }
                            state {
                              name: "S"
                              on { token: "X" to: "S" }
                              on { token: "END" effects: EMIT }
                            }
                          )pb",
                          "count");
  ASSERT_TRUE(g.ok()) << g.status();
  Driver d(*g, 3);
  d.Hold(P(G::kOne, G::kOne), 12);
  EXPECT_EQ(d.decoder_.accepted_tokens().size(), 1u);
  d.Nothing(1);
  d.Hold(P(G::kOne, G::kOne), 3);
  EXPECT_EQ(d.decoder_.accepted_tokens().size(), 2u);
  d.Hold(P(G::kTwo, G::kTwo), 1);  // another observation also releases
  d.Hold(P(G::kOne, G::kOne), 3);
  d.Hold(P(G::kOk, G::kOk), 3);
  EXPECT_THAT(d.instructions, ElementsAre("END"));
  EXPECT_EQ(d.last_emitted->tokens.size(), 4u);
}

TEST(DecoderTest, PartialInstructionIsAbandonedAfterTimeout) {
  Driver d(DefaultGrammar(), 2);
  d.Sign({P(G::kZero, G::kZero), P(G::kFive, G::kFive)}, 2);
  d.Wait(absl::Seconds(29));
  d.Nothing(1);
  EXPECT_THAT(d.abandoned, IsEmpty());
  d.Wait(absl::Seconds(2));
  d.Nothing(1);
  EXPECT_THAT(d.abandoned, ElementsAre("STOP HOVER"));
  EXPECT_EQ(d.events.back(), EventKind::kInstructionAbandoned);
  EXPECT_EQ(d.decoder_.state(), d.decoder_.grammar().start_state());
  // GO alone now emits nothing: the abandoned part is gone.
  d.Sign({P(G::kOk, G::kOk)}, 2);
  EXPECT_THAT(d.instructions, IsEmpty());
  // And a new instruction decodes normally.
  d.Sign(SixInstructions()[3].tokens, 2);
  EXPECT_THAT(d.instructions, ElementsAre("STOP EXEC 1 GO"));
}

// Seed 9000002 of the pilot's closed loop: a stray CONTD read on the
// swimming diver left a partial instruction, and the diver's STOP came as it
// timed out. Ignored under CONTD, STOP is taken once the partial is gone.
TEST(DecoderTest, ATokenHeldAcrossTheAbandonmentIsTakenAfterIt) {
  Driver d(DefaultGrammar(), 3);
  d.Sign({P(G::kPic, G::kZero)}, 3);  // CONTD
  d.Wait(absl::Seconds(28));
  d.Hold(P(G::kZero, G::kZero), 9);  // STOP: no transition after CONTD.
  EXPECT_THAT(d.events,
              ElementsAre(EventKind::kTokenAccepted, EventKind::kTokenIgnored));
  EXPECT_THAT(d.abandoned, IsEmpty());
  d.Wait(absl::Seconds(1));
  d.Hold(P(G::kZero, G::kZero), 2);
  EXPECT_THAT(d.abandoned, ElementsAre("CONTD"));
  EXPECT_THAT(
      d.events,
      ElementsAre(EventKind::kTokenAccepted, EventKind::kTokenIgnored,
                  EventKind::kInstructionAbandoned, EventKind::kTokenAccepted));
  EXPECT_EQ(d.decoder_.PartialText(), "STOP");
  d.Nothing(2);
  d.Sign({P(G::kFive, G::kFive), P(G::kOk, G::kFive), P(G::kOk, G::kOk)}, 3);
  EXPECT_THAT(d.instructions, ElementsAre("STOP HOVER 50s GO"));
}

TEST(DecoderTest, TimeoutIsConfigurable) {
  Driver d(DefaultGrammar(), 2);
  d.decoder_.set_options(
      {.hold_frames = 2, .abandon_timeout = absl::Seconds(5)});
  d.Sign({P(G::kZero, G::kZero)}, 2);
  d.Wait(absl::Seconds(6));
  d.Nothing(1);
  EXPECT_THAT(d.abandoned, ElementsAre("STOP"));
}

TEST(DecoderTest, ResetDropsThePartialInstruction) {
  Driver d(DefaultGrammar(), 2);
  d.Sign({P(G::kZero, G::kZero), P(G::kPic, G::kTwo)}, 2);
  EXPECT_EQ(d.decoder_.Reset(), "STOP EXEC");
  EXPECT_EQ(d.decoder_.Reset(), "");
  d.Sign({P(G::kOk, G::kOne), P(G::kOk, G::kOk)}, 2);
  EXPECT_THAT(d.instructions, IsEmpty());
}

TEST(DecoderTest, HoldThresholdChangeAppliesToTheNextFrame) {
  Driver d(DefaultGrammar(), 10);
  d.Hold(P(G::kZero, G::kZero), 3);
  d.decoder_.set_options({.hold_frames = 2});
  d.Hold(P(G::kZero, G::kZero), 1);
  EXPECT_THAT(d.events, ElementsAre(EventKind::kTokenAccepted));
  d.decoder_.set_options({.hold_frames = 0});  // taken as 1
  EXPECT_EQ(d.decoder_.options().hold_frames, 1);
}

TEST(DecoderTest, MenuGrammarSelectsAMenuWithoutEndToken) {
  auto g = LoadBuiltinGrammar("menu");
  ASSERT_TRUE(g.ok()) << g.status();
  Driver d(*g, 10);
  d.Sign({P(G::kOk, G::kOk), P(G::kThree, G::kThree)}, 10);
  EXPECT_THAT(d.instructions, ElementsAre("MENU 3"));
  ASSERT_EQ(d.last_emitted->clauses.size(), 1u);
  EXPECT_EQ(d.last_emitted->clauses[0].program, 3);
  EXPECT_EQ(d.last_emitted->kind, "MENU");
  // STOP's pair {0,0} is "ITEM 0" here and means nothing outside the menu.
  d.Sign({P(G::kZero, G::kZero)}, 10);
  EXPECT_EQ(d.instructions.size(), 1u);
}

// ../shared/data/real/hover: a person signing STOP HOVER GO, labelled per
// frame. The labels (not the images: gestures come in a later issue) must
// decode to the labelled instruction at the labelled hold threshold.
TEST(DecoderTest, RealHoverLabelsDecodeToTheirInstruction) {
  const char* shared = std::getenv("DIVERLINK_SHARED");
  const std::string path =
      (shared ? std::string(shared)
              : std::string(DIVERLINK_SOURCE_DIR) + "/../shared") +
      "/data/real/hover/labels.csv";
  std::ifstream in(path);
  if (!in) GTEST_SKIP() << "no real data at " << path;
  const std::map<std::string, Gesture> names = {
      {"0", G::kZero},    {"1", G::kOne},       {"2", G::kTwo},
      {"3", G::kThree},   {"4", G::kFour},      {"5", G::kFive},
      {"left", G::kLeft}, {"right", G::kRight}, {"pic", G::kPic},
      {"ok", G::kOk}};
  std::vector<GesturePair> frames;
  std::string expected, line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#' || line.rfind("frame,", 0) == 0)
      continue;
    const std::vector<std::string> cells = absl::StrSplit(line, ',');
    if (cells[0] == "expected_instruction") {
      expected = cells[1];
      continue;
    }
    ASSERT_EQ(cells.size(), 3u) << line;
    frames.push_back(P(names.at(cells[1]), names.at(cells[2])));
  }
  ASSERT_FALSE(expected.empty());
  Driver d(DefaultGrammar(), 2);  // The file's stated hold threshold.
  for (const GesturePair& p : frames) d.Frame(p);
  EXPECT_THAT(d.instructions, ElementsAre(expected));
}

}  // namespace
}  // namespace diverlink::fsm
