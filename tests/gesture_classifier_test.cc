// SPDX-License-Identifier: Apache-2.0
//
// The gesture classifier with the shipped CNN: read as seen it names the
// network's most probable gesture; read with the mirror it averages the
// crop's probabilities and the mirrored crop's with left and right swapped,
// so a left hand stays a left hand.

#include "perception/gesture_classifier.h"

#include <algorithm>
#include <utility>
#include <vector>

#include "gtest/gtest.h"
#include "opencv2/core.hpp"
#include "perception/builtin_models.h"
#include "tests/water_hands.h"

namespace diverlink::perception {
namespace {

using fsm::Gesture;

constexpr size_t kLeft = static_cast<size_t>(Gesture::kLeft);
constexpr size_t kRight = static_cast<size_t>(Gesture::kRight);

// A frame with one hand showing `gesture`; `box` gets its box.
cv::Mat FrameWithHand(Gesture gesture, cv::Rect2f& box) {
  std::vector<cv::Rect> boxes;
  cv::Mat frame = testing::WaterWithHands(
      cv::Size(320, 240), {{gesture, cv::Point2f(160, 170)}}, 36, &boxes);
  box = boxes[0];
  return frame;
}

class GestureClassifierTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto model = LoadBuiltinDetectorModel(kDefaultGestureModel);
    ASSERT_TRUE(model.ok()) << model.status();
    auto classifier = GestureClassifier::Create(*model);
    ASSERT_TRUE(classifier.ok()) << classifier.status();
    classifier_ = *std::move(classifier);
    auto network = OnnxClassifier::Create(*model);
    ASSERT_TRUE(network.ok()) << network.status();
    network_ = *std::move(network);
  }

  std::vector<float> Probabilities(const cv::Mat& bgr, const cv::Rect2f& box,
                                   CropView view) {
    std::vector<float> p;
    const absl::Status s = network_->Classify(bgr, box, p, view);
    EXPECT_TRUE(s.ok()) << s;
    return p;
  }

  std::unique_ptr<GestureClassifier> classifier_;
  std::unique_ptr<OnnxClassifier> network_;
};

TEST_F(GestureClassifierTest, AsSeenNamesTheMostProbableGesture) {
  cv::Rect2f box;
  const cv::Mat frame = FrameWithHand(Gesture::kFive, box);
  const std::vector<float> p = Probabilities(frame, box, CropView::kAsSeen);
  ASSERT_EQ(p.size(), fsm::kGestureCount);
  const auto best = std::max_element(p.begin(), p.end());
  auto hand = classifier_->Classify(frame, box, HandReading::kAsSeen);
  ASSERT_TRUE(hand.ok()) << hand.status();
  EXPECT_EQ(hand->gesture, static_cast<Gesture>(best - p.begin()));
  EXPECT_FLOAT_EQ(hand->confidence, *best);
  EXPECT_EQ(hand->box, box);
}

TEST_F(GestureClassifierTest, WithTheMirrorALeftHandStaysLeft) {
  cv::Rect2f box;
  const cv::Mat frame = FrameWithHand(Gesture::kLeft, box);
  const std::vector<float> seen = Probabilities(frame, box, CropView::kAsSeen);
  const std::vector<float> mirrored =
      Probabilities(frame, box, CropView::kMirrored);
  ASSERT_EQ(seen.size(), fsm::kGestureCount);
  ASSERT_EQ(mirrored.size(), fsm::kGestureCount);
  // The test means something only if the CNN tells the two apart: the
  // hand reads as left, its mirror image as right.
  ASSERT_GT(seen[kLeft], 0.5f);
  ASSERT_GT(mirrored[kRight], 0.5f);

  auto hand = classifier_->Classify(frame, box, HandReading::kWithMirror);
  ASSERT_TRUE(hand.ok()) << hand.status();
  EXPECT_EQ(hand->gesture, Gesture::kLeft);
  EXPECT_FLOAT_EQ(hand->confidence, (seen[kLeft] + mirrored[kRight]) / 2);
}

TEST_F(GestureClassifierTest, ErrorsAreTheNetworksWhicheverTheReading) {
  const cv::Mat frame(240, 320, CV_8UC3, cv::Scalar(40, 80, 120));
  for (HandReading reading : {HandReading::kAsSeen, HandReading::kWithMirror}) {
    auto hand =
        classifier_->Classify(frame, cv::Rect2f(500, 500, 10, 10), reading);
    EXPECT_EQ(hand.status().code(), absl::StatusCode::kInvalidArgument);
  }
}

}  // namespace
}  // namespace diverlink::perception
