// SPDX-License-Identifier: Apache-2.0
//
// `diverlink-eval gestures` refuses bad options before it renders or builds
// anything (a whole run takes minutes: docs/gestures.md measures it).

#include "eval/gesture_eval.h"

#include <cstdio>
#include <memory>

#include "gtest/gtest.h"

namespace diverlink::eval {
namespace {

class GestureEvalOptionsTest : public ::testing::Test {
 protected:
  // Counts the recognizers asked for; a refused run asks for none.
  absl::Status Run(const GestureEvalOptions& options) {
    RecognizerFactory make = [this]()
        -> absl::StatusOr<std::unique_ptr<perception::GestureRecognizer>> {
      ++recognizers_made_;
      return absl::InternalError("the run should have been refused");
    };
    std::FILE* out = std::tmpfile();
    absl::Status s = RunGestureEval(options, make, out);
    printed_ = std::ftell(out);
    std::fclose(out);
    return s;
  }
  int recognizers_made_ = 0;
  long printed_ = -1;
};

TEST_F(GestureEvalOptionsTest, VideoSetsOutOfRangeAreRefused) {
  for (int sets : {0, -1, kMaxVideoSets + 1}) {
    GestureEvalOptions options;
    options.video_sets = sets;
    const absl::Status s = Run(options);
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << sets;
    EXPECT_NE(s.message().find("--video_sets must be 1-10"),
              absl::string_view::npos)
        << s;
  }
  EXPECT_EQ(recognizers_made_, 0);
  EXPECT_EQ(printed_, 0);
}

TEST_F(GestureEvalOptionsTest, TrainingSplitAndEmptyRunsAreRefused) {
  GestureEvalOptions train;
  train.split = sim::Split::kTrain;
  EXPECT_EQ(Run(train).code(), absl::StatusCode::kInvalidArgument);
  GestureEvalOptions no_hold;
  no_hold.hold_frames = 0;
  const absl::Status s = Run(no_hold);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("--hold_frames"), absl::string_view::npos) << s;
  EXPECT_EQ(recognizers_made_, 0);
  EXPECT_EQ(printed_, 0);
}

}  // namespace
}  // namespace diverlink::eval
