// SPDX-License-Identifier: Apache-2.0
//
// The gesture vote over a scripted recognizer: a misread frame inside a hold
// is outvoted, a new gesture takes over once it out-scores the old one,
// hands are never invented, a long pause starts the vote over, errors and
// Reset behave, bad windows are refused.

#include "perception/gesture_vote.h"

#include <deque>
#include <memory>
#include <utility>
#include <vector>

#include "gtest/gtest.h"

namespace diverlink::perception {
namespace {

using fsm::Gesture;

// Answers each Recognize with the next scripted frame (hands or an error).
class ScriptedRecognizer : public GestureRecognizer {
 public:
  explicit ScriptedRecognizer(
      std::deque<absl::StatusOr<std::vector<HandDetection>>> frames,
      int* resets)
      : frames_(std::move(frames)), resets_(resets) {}
  absl::StatusOr<std::vector<HandDetection>> Recognize(const cv::Mat&,
                                                       absl::Time) override {
    auto next = std::move(frames_.front());
    frames_.pop_front();
    return next;
  }
  void Reset() override { ++*resets_; }

 private:
  std::deque<absl::StatusOr<std::vector<HandDetection>>> frames_;
  int* resets_;
};

HandDetection Hand(HandSide side, Gesture gesture, float confidence = 1,
                   float x = 0) {
  HandDetection h;
  h.box = cv::Rect2f(x, 10, 20, 20);
  h.side = side;
  h.gesture = gesture;
  h.confidence = confidence;
  return h;
}

std::vector<HandDetection> Left(Gesture gesture, float confidence = 1,
                                float x = 0) {
  return {Hand(HandSide::kLeft, gesture, confidence, x)};
}

class GestureVoteTest : public ::testing::Test {
 protected:
  // The vote over `frames`, one result per frame.
  std::vector<absl::StatusOr<std::vector<HandDetection>>> Run(
      int window, std::deque<absl::StatusOr<std::vector<HandDetection>>> frames,
      bool reset_after_first = false) {
    const size_t count = frames.size();
    auto vote = GestureVote::Create(
        window,
        std::make_unique<ScriptedRecognizer>(std::move(frames), &resets_));
    EXPECT_TRUE(vote.ok()) << vote.status();
    std::vector<absl::StatusOr<std::vector<HandDetection>>> out;
    absl::Time t = absl::UnixEpoch();
    for (size_t i = 0; i < count; ++i) {
      out.push_back((*vote)->Recognize(image_, t));
      if (i == 0 && reset_after_first) (*vote)->Reset();
      t += absl::Milliseconds(100);
    }
    return out;
  }

  // The left hand's gesture of each result (kFour standing for "no hand",
  // which the scripts never show).
  static std::vector<Gesture> LeftGestures(
      const std::vector<absl::StatusOr<std::vector<HandDetection>>>& results) {
    std::vector<Gesture> g;
    for (const auto& r : results) {
      EXPECT_TRUE(r.ok()) << r.status();
      g.push_back(r->empty() ? Gesture::kFour : (*r)[0].gesture);
    }
    return g;
  }

  cv::Mat image_ = cv::Mat::zeros(48, 64, CV_8UC3);
  int resets_ = 0;
};

TEST_F(GestureVoteTest, WindowOfOnePassesHandsThrough) {
  auto out = Run(1, {Left(Gesture::kZero, 0.7f), Left(Gesture::kOk, 0.4f)});
  ASSERT_EQ(out.size(), 2u);
  EXPECT_EQ(LeftGestures(out),
            (std::vector<Gesture>{Gesture::kZero, Gesture::kOk}));
  EXPECT_FLOAT_EQ((*out[1])[0].confidence, 0.4f);
}

TEST_F(GestureVoteTest, OneMisreadFrameInAHoldIsOutvoted) {
  auto out =
      Run(5, {Left(Gesture::kZero), Left(Gesture::kZero), Left(Gesture::kZero),
              Left(Gesture::kOne, 0.9f, 33), Left(Gesture::kZero)});
  EXPECT_EQ(LeftGestures(out), std::vector<Gesture>(5, Gesture::kZero));
  // The misread frame keeps its own box; its confidence is the winner's
  // mean over the four frames seen so far.
  EXPECT_FLOAT_EQ((*out[3])[0].box.x, 33);
  EXPECT_FLOAT_EQ((*out[3])[0].confidence, 3.0f / 4);
}

TEST_F(GestureVoteTest, ANewGestureTakesOverOnceItOutscoresTheOld) {
  std::deque<absl::StatusOr<std::vector<HandDetection>>> frames(
      5, Left(Gesture::kPic));
  for (int i = 0; i < 3; ++i) frames.push_back(Left(Gesture::kOk));
  const std::vector<Gesture> g = LeftGestures(Run(5, std::move(frames)));
  EXPECT_EQ(g[5], Gesture::kPic);  // 4 pic against 1 ok.
  EXPECT_EQ(g[6], Gesture::kPic);  // 3 against 2.
  EXPECT_EQ(g[7], Gesture::kOk);   // 2 against 3.
}

TEST_F(GestureVoteTest, ATieGoesToTheNewestFrame) {
  const std::vector<Gesture> g =
      LeftGestures(Run(2, {Left(Gesture::kLeft), Left(Gesture::kRight)}));
  EXPECT_EQ(g[1], Gesture::kRight);
}

TEST_F(GestureVoteTest, HandsAreNeverInventedAndAbsenceAgesVotesOut) {
  std::vector<HandDetection> both = {Hand(HandSide::kLeft, Gesture::kTwo),
                                     Hand(HandSide::kRight, Gesture::kFive)};
  auto out = Run(3, {both, Left(Gesture::kTwo), std::vector<HandDetection>{},
                     std::vector<HandDetection>{},
                     std::vector<HandDetection>{
                         Hand(HandSide::kRight, Gesture::kThree, 0.2f)}});
  ASSERT_EQ(out[1]->size(), 1u);  // The right hand is not carried over.
  EXPECT_TRUE(out[2]->empty());
  // Two empty frames and this one fill the window: the old five is gone.
  ASSERT_EQ(out[4]->size(), 1u);
  EXPECT_EQ((*out[4])[0].gesture, Gesture::kThree);
  EXPECT_EQ((*out[4])[0].side, HandSide::kRight);
}

TEST_F(GestureVoteTest, SidesVoteApart) {
  std::vector<HandDetection> both = {Hand(HandSide::kLeft, Gesture::kZero),
                                     Hand(HandSide::kRight, Gesture::kPic)};
  std::vector<HandDetection> swapped = {Hand(HandSide::kLeft, Gesture::kPic),
                                        Hand(HandSide::kRight, Gesture::kZero)};
  auto out = Run(3, {both, both, swapped});
  ASSERT_EQ(out[2]->size(), 2u);
  EXPECT_EQ((*out[2])[0].gesture, Gesture::kZero);
  EXPECT_EQ((*out[2])[1].gesture, Gesture::kPic);
}

TEST_F(GestureVoteTest, AnErrorIsReturnedAndChangesNoVote) {
  auto out = Run(2, {Left(Gesture::kOk), absl::InternalError("model failed"),
                     Left(Gesture::kPic, 0.5f)});
  EXPECT_EQ(out[1].status().code(), absl::StatusCode::kInternal);
  EXPECT_EQ(out[1].status().message(), "model failed");
  // Had the error counted as a frame without hands, pic would win alone.
  EXPECT_EQ((*out[2])[0].gesture, Gesture::kOk);
}

TEST_F(GestureVoteTest, ResetForgetsTheVotesAndResetsTheWrappedRecognizer) {
  auto out = Run(5, {Left(Gesture::kOk), Left(Gesture::kPic, 0.1f)},
                 /*reset_after_first=*/true);
  EXPECT_EQ(resets_, 1);
  EXPECT_EQ((*out[1])[0].gesture, Gesture::kPic);
}

TEST_F(GestureVoteTest, APauseLongerThanMaxGapStartsTheVoteOver) {
  for (const absl::Duration pause :
       {GestureVote::kMaxGap, GestureVote::kMaxGap + absl::Milliseconds(1)}) {
    auto vote = GestureVote::Create(
        5, std::make_unique<ScriptedRecognizer>(
               std::deque<absl::StatusOr<std::vector<HandDetection>>>{
                   Left(Gesture::kOk), Left(Gesture::kOk),
                   Left(Gesture::kPic, 0.5f), Left(Gesture::kPic, 0.5f)},
               &resets_));
    ASSERT_TRUE(vote.ok()) << vote.status();
    const absl::Time t = absl::UnixEpoch();
    ASSERT_TRUE((*vote)->Recognize(image_, t).ok());
    ASSERT_TRUE((*vote)->Recognize(image_, t + absl::Milliseconds(100)).ok());
    // After the pause, a pic against the two oks before it.
    const absl::Time resumed = t + absl::Milliseconds(100) + pause;
    auto after = (*vote)->Recognize(image_, resumed);
    ASSERT_TRUE(after.ok()) << after.status();
    ASSERT_EQ(after->size(), 1u);
    const bool over = pause > GestureVote::kMaxGap;
    EXPECT_EQ((*after)[0].gesture, over ? Gesture::kPic : Gesture::kOk)
        << "pause " << pause;
    // Once over, only the frames since the pause vote (two pics at 0.5
    // lose to two oks at 1 otherwise).
    auto next = (*vote)->Recognize(image_, resumed + absl::Milliseconds(100));
    ASSERT_TRUE(next.ok()) << next.status();
    ASSERT_EQ(next->size(), 1u);
    EXPECT_EQ((*next)[0].gesture, over ? Gesture::kPic : Gesture::kOk);
    EXPECT_FLOAT_EQ((*next)[0].confidence, over ? 0.5f : 2.0f / 4);
  }
  EXPECT_EQ(resets_, 0);  // The wrapped recognizer minds its own gaps.
}

TEST(GestureVoteCreateTest, RefusesBadWindowsAndNoRecognizer) {
  int resets = 0;
  for (int window : {0, -1, GestureVote::kMaxWindowFrames + 1}) {
    auto vote = GestureVote::Create(
        window,
        std::make_unique<ScriptedRecognizer>(
            std::deque<absl::StatusOr<std::vector<HandDetection>>>{}, &resets));
    EXPECT_EQ(vote.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_NE(vote.status().message().find("window_frames must be 1-30"),
              absl::string_view::npos)
        << vote.status();
  }
  EXPECT_EQ(GestureVote::Create(3, nullptr).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace diverlink::perception
