// SPDX-License-Identifier: Apache-2.0
//
// A tiny run of `diverlink-eval markers`: one episode of one cell, with
// stand-in hand pipelines (the shipped models are not what is tested).

#include "eval/marker_eval.h"

#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "gtest/gtest.h"

namespace diverlink::eval {
namespace {

// Reports the same fixed token on every frame: right on no frame of a scene
// that holds other tokens, false on every transition.
class FixedToken : public perception::GestureRecognizer {
 public:
  absl::StatusOr<std::vector<perception::HandDetection>> Recognize(
      const cv::Mat&, absl::Time) override {
    perception::HandDetection left, right;
    left.side = perception::HandSide::kLeft;
    right.side = perception::HandSide::kRight;
    left.gesture = right.gesture = fsm::Gesture::kThree;  // In no token.
    left.confidence = right.confidence = 1;
    return std::vector<perception::HandDetection>{left, right};
  }
  void Reset() override {}
};

RecognizerFactory Fixed() {
  return
      []() -> absl::StatusOr<std::unique_ptr<perception::GestureRecognizer>> {
        return std::make_unique<FixedToken>();
      };
}

TEST(MarkerEvalTest, CardsAtOneAndTwoMetresInThePoolAreMostlyRead) {
  MarkerEvalOptions options;
  options.split = sim::Split::kVal;  // The smoke test reads no test seeds.
  options.episodes = 1;
  options.frames = 30;
  options.presets = {"pool"};
  options.distances_m = {1, 2};
  std::vector<MarkerCell> cells;
  char* text = nullptr;
  size_t size = 0;
  std::FILE* out = open_memstream(&text, &size);
  ASSERT_NE(out, nullptr);
  const absl::Status s = RunMarkerEval(options, Fixed(), Fixed(), out, &cells);
  std::fclose(out);
  const std::string table(text, size);
  std::free(text);
  ASSERT_TRUE(s.ok()) << s;

  ASSERT_EQ(cells.size(), 2u);
  EXPECT_NE(table.find("| water | distance |"), std::string::npos) << table;
  EXPECT_NE(table.find("| pool | 1 m |"), std::string::npos) << table;
  EXPECT_NE(table.find("| pool | 2 m |"), std::string::npos) << table;
  for (const MarkerCell& c : cells) {
    SCOPED_TRACE(c.distance_m);
    EXPECT_EQ(c.preset, "pool");
    ASSERT_GT(c.card_frames, 10);
    ASSERT_GT(c.token_frames, 10);
    ASSERT_GT(c.transition_frames, 0);
    // Most shown cards are detected, and read as the held token.
    EXPECT_GE(c.cards_detected * 3, c.card_frames * 2)
        << c.cards_detected << " / " << c.card_frames;
    EXPECT_GE(c.marker_tokens * 2, c.token_frames)
        << c.marker_tokens << " / " << c.token_frames;
    EXPECT_LE(c.marker_tokens, c.token_frames);
    // Turned-away cards show no marker, so no token on transitions.
    EXPECT_EQ(c.marker_false, 0);
    // The stand-in hands are never right and always a false token.
    EXPECT_EQ(c.region_tokens, 0);
    EXPECT_EQ(c.detector_tokens, 0);
    EXPECT_EQ(c.region_false, c.transition_frames);
    EXPECT_EQ(c.detector_false, c.transition_frames);
  }
  MarkerEvalOptions train = options;
  train.split = sim::Split::kTrain;
  EXPECT_EQ(RunMarkerEval(train, Fixed(), Fixed(), stderr).code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace diverlink::eval
