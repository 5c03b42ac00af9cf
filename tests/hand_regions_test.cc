// SPDX-License-Identifier: Apache-2.0
//
// Tests of hand-region selection (perception/hand_regions.h) on hands drawn
// by the sim's hand model, and of the side rule (gesture_recognizer.h).

#include "perception/hand_regions.h"

#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/time/time.h"
#include "fsm/grammar.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "opencv2/imgproc.hpp"
#include "perception/builtin_models.h"
#include "perception/gesture_recognizer.h"
#include "perception/region_gesture_recognizer.h"
#include "tests/water_hands.h"

namespace diverlink::perception {
namespace {

using fsm::Gesture;
using ::testing::HasSubstr;

float Iou(const cv::Rect2f& a, const cv::Rect2f& b) {
  const float inter = (a & b).area();
  return inter / (a.area() + b.area() - inter);
}

// A 640x480 frame of `hands` (gesture, wrist), the first the diver's right
// hand, the second the left, and so on; `boxes` gets their boxes.
cv::Mat WaterFrame(const std::vector<std::pair<Gesture, cv::Point2f>>& hands,
                   std::vector<cv::Rect>* boxes, float palm_width = 30) {
  std::vector<testing::WaterHand> drawn;
  for (size_t i = 0; i < hands.size(); ++i) {
    drawn.push_back({hands[i].first, hands[i].second, i % 2 == 0});
  }
  return testing::WaterWithHands(cv::Size(640, 480), drawn, palm_width, boxes);
}

HandRegionOptions WaterOptions() {
  HandRegionOptions options;
  options.colours = *HandColourPreset("skin-water");
  return options;
}

std::shared_ptr<const ContourBank> Bank() {
  auto bank = BuiltinContourBank();
  EXPECT_TRUE(bank.ok()) << bank.status();
  return *bank;
}

TEST(HandColourPresetTest, UnknownNameListsTheKnownOnes) {
  auto preset = HandColourPreset("skin-martian");
  ASSERT_EQ(preset.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(preset.status().message(), HasSubstr("skin-martian"));
  EXPECT_THAT(preset.status().message(), HasSubstr("glove-yellow"));
  for (const std::string& name : HandColourPresetNames()) {
    EXPECT_TRUE(HandColourPreset(name).ok()) << name;
  }
}

TEST(ContourBankTest, BuiltinBankHoldsBothHandsOfEveryGesture) {
  EXPECT_EQ(Bank()->size(), 4 * fsm::kGestureCount);
}

TEST(ContourBankTest, YamlRoundTripKeepsTheShapes) {
  auto bank = Bank();
  auto again = ContourBank::FromYaml(bank->ToYaml(), "again.yml");
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_EQ((*again)->size(), bank->size());
  EXPECT_EQ((*again)->ToYaml(), bank->ToYaml());
}

TEST(ContourBankTest, BadFilesAreRefusedNamingTheFileAndOutline) {
  auto unknown = ContourBank::FromYaml(
      "%YAML:1.0\n---\noutlines:\n  - { gesture: wave, points: [0, 0, 1, 0, "
      "1, 1, 0, 1, 0.5, 2] }\n",
      "lab.yml");
  ASSERT_EQ(unknown.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(unknown.status().message(), HasSubstr("lab.yml"));
  EXPECT_THAT(unknown.status().message(), HasSubstr("\"wave\""));

  auto short_outline = ContourBank::FromYaml(
      "%YAML:1.0\n---\noutlines:\n  - { gesture: ok, points: [0, 0, 1, 0, 1, "
      "1] }\n",
      "lab.yml");
  ASSERT_EQ(short_outline.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(short_outline.status().message(), HasSubstr("outline 0"));

  auto not_yaml = ContourBank::FromYaml("%YAML:1.0\n---\nfoo: 1\n", "x.yml");
  ASSERT_EQ(not_yaml.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(not_yaml.status().message(), HasSubstr("outlines"));
}

TEST(HandRegionSelectorTest, FindsBothHandsOfASignerUnderWater) {
  for (Gesture g : {Gesture::kZero, Gesture::kTwo, Gesture::kFive,
                    Gesture::kLeft, Gesture::kPic, Gesture::kOk}) {
    std::vector<cv::Rect> truth;
    cv::Mat frame = WaterFrame({{g, {200, 260}}, {g, {440, 260}}}, &truth);
    HandRegionSelector selector(WaterOptions(), Bank());
    auto regions = selector.Select(frame, absl::UnixEpoch());
    ASSERT_TRUE(regions.ok()) << regions.status();
    std::string found_regions;
    for (const HandRegion& r : *regions) {
      found_regions +=
          absl::StrCat(" [", r.box.x, ",", r.box.y, " ", r.box.width, "x",
                       r.box.height, " d=", r.match.distance, "]");
    }
    for (const cv::Rect& hand : truth) {
      bool found = false;
      for (const HandRegion& r : *regions) {
        found = found || Iou(r.box, cv::Rect2f(hand)) >= 0.5f;
      }
      EXPECT_TRUE(found) << fsm::GestureName(g) << " hand at " << hand
                         << "; regions:" << found_regions;
    }
  }
}

TEST(HandRegionSelectorTest, DescribesTheContour) {
  std::vector<cv::Rect> truth;
  cv::Mat frame = WaterFrame({{Gesture::kFive, {320, 300}}}, &truth, 60);
  HandRegionSelector selector(WaterOptions(), Bank());
  auto regions = selector.Select(frame, absl::UnixEpoch());
  ASSERT_TRUE(regions.ok()) << regions.status();
  ASSERT_FALSE(regions->empty());
  const HandRegion& r = regions->front();
  EXPECT_TRUE(cv::Rect2f(truth[0]).contains(r.hull_centre));
  EXPECT_GE(r.hull.size(), 5u);
  // An open palm: gaps between the five fingers, fingertips on the hull.
  EXPECT_GE(r.defects.size(), 3u);
  EXPECT_GE(r.curvature_points.size(), 4u);
}

TEST(HandRegionSelectorTest, IgnoresWaterAndNonHandShapes) {
  cv::Mat frame(480, 640, CV_8UC3, cv::Scalar(140, 115, 30));
  // A long bar of skin colour (a fin, a rope): not a hand shape.
  cv::rectangle(frame, cv::Rect(100, 300, 300, 12), cv::Scalar(76, 102, 107),
                cv::FILLED);
  HandRegionSelector selector(WaterOptions(), Bank());
  auto regions = selector.Select(frame, absl::UnixEpoch());
  ASSERT_TRUE(regions.ok()) << regions.status();
  EXPECT_TRUE(regions->empty());
}

TEST(HandRegionSelectorTest, CachedHandsWinTheCutOverFarRegions) {
  // Two hands in the frame; room for one region only.
  std::vector<cv::Rect> truth;
  cv::Mat frame = WaterFrame(
      {{Gesture::kFive, {150, 300}}, {Gesture::kFive, {520, 300}}}, &truth);
  HandRegionOptions options = WaterOptions();
  options.max_regions = 1;
  HandRegionSelector selector(options, Bank());
  const absl::Time t0 = absl::UnixEpoch();
  for (const cv::Rect& seen : truth) {
    const cv::Rect2f hand(seen);
    // The last pair was seen around this hand: it wins the cut.
    selector.Remember({hand, hand + cv::Point2f(0, 10)}, t0);
    auto regions = selector.Select(frame, t0 + absl::Milliseconds(100));
    ASSERT_TRUE(regions.ok());
    ASSERT_EQ(regions->size(), 1u);
    EXPECT_GE(Iou(regions->front().box, hand), 0.5f) << seen;
    EXPECT_FALSE(regions->front().outlier);
  }
  // After the cache's lifetime, or a reset, every region is a candidate.
  options.max_regions = 4;
  HandRegionSelector wide(options, Bank());
  wide.Remember({cv::Rect2f(truth[0]), cv::Rect2f(truth[0])}, t0);
  auto later = wide.Select(frame, t0 + absl::Seconds(2));
  ASSERT_TRUE(later.ok());
  EXPECT_EQ(later->size(), 2u);
  for (const HandRegion& r : *later) EXPECT_FALSE(r.outlier);
  wide.Remember({cv::Rect2f(truth[0]), cv::Rect2f(truth[0])}, t0);
  wide.Reset();
  auto after_reset = wide.Select(frame, t0);
  ASSERT_TRUE(after_reset.ok());
  for (const HandRegion& r : *after_reset) EXPECT_FALSE(r.outlier);
}

TEST(HandRegionSelectorTest, AStaleCacheDoesNotLockOutTheHands) {
  std::vector<cv::Rect> truth;
  cv::Mat frame = WaterFrame({{Gesture::kFive, {500, 300}}}, &truth);
  HandRegionSelector selector(WaterOptions(), Bank());
  const absl::Time t0 = absl::UnixEpoch();
  // The last pair was far to the left; no region agrees with it now.
  selector.Remember({cv::Rect2f(40, 250, 30, 40), cv::Rect2f(90, 250, 30, 40)},
                    t0);
  auto regions = selector.Select(frame, t0 + absl::Milliseconds(100));
  ASSERT_TRUE(regions.ok());
  ASSERT_EQ(regions->size(), 1u);
  EXPECT_TRUE(regions->front().outlier);
  // A single hand is not a sighting: it does not replace the cache.
  selector.Remember({cv::Rect2f(500, 250, 30, 40)}, t0);
  auto again = selector.Select(frame, t0 + absl::Milliseconds(200));
  ASSERT_TRUE(again.ok());
  ASSERT_EQ(again->size(), 1u);
  EXPECT_TRUE(again->front().outlier);
}

TEST(HandRegionSelectorTest, RefusesNonBgrImages) {
  HandRegionSelector selector(WaterOptions(), Bank());
  EXPECT_EQ(selector.Select(cv::Mat(), absl::UnixEpoch()).status().code(),
            absl::StatusCode::kInvalidArgument);
  cv::Mat grey(48, 64, CV_8U, cv::Scalar(0));
  EXPECT_EQ(selector.Select(grey, absl::UnixEpoch()).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(RegionGestureRecognizerTest, NeedsAClassifierOfTheTenGestures) {
  auto diver = LoadBuiltinDetectorModel(kDefaultDiverModel);
  ASSERT_TRUE(diver.ok()) << diver.status();
  auto wrong = RegionGestureRecognizer::Create({}, Bank(), *diver);
  ASSERT_EQ(wrong.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(wrong.status().message(), HasSubstr("builtin:diver-compact"));
  EXPECT_THAT(wrong.status().message(), HasSubstr("ten gestures"));

  auto gestures = LoadBuiltinDetectorModel(kDefaultGestureModel);
  ASSERT_TRUE(gestures.ok()) << gestures.status();
  EXPECT_TRUE(RegionGestureRecognizer::Create({}, Bank(), *gestures).ok());
  EXPECT_EQ(
      RegionGestureRecognizer::Create({}, nullptr, *gestures).status().code(),
      absl::StatusCode::kInvalidArgument);
}

TEST(AssignSidesTest, TheHandOnTheImageRightIsTheDiversLeft) {
  auto hands =
      AssignSides({{cv::Rect2f(100, 100, 30, 30), Gesture::kOk, 0.9f},
                   {cv::Rect2f(500, 100, 30, 30), Gesture::kPic, 0.8f}},
                  640, 50.0f / 800);
  ASSERT_EQ(hands.size(), 2u);
  auto token = TokenOf(hands);
  ASSERT_TRUE(token.has_value());
  EXPECT_EQ(token->left, Gesture::kPic);
  EXPECT_EQ(token->right, Gesture::kOk);
}

TEST(AssignSidesTest, TwoDetectionsOfOneHandAreOneHand) {
  // Same class, centres 20 px apart at 640 px (the rule needs 40 px).
  auto hands =
      AssignSides({{cv::Rect2f(400, 100, 30, 30), Gesture::kFive, 0.9f},
                   {cv::Rect2f(420, 110, 30, 30), Gesture::kFive, 0.7f},
                   {cv::Rect2f(80, 100, 30, 30), Gesture::kFive, 0.6f}},
                  640, 50.0f / 800);
  ASSERT_EQ(hands.size(), 2u);
  EXPECT_EQ(hands[0].side, HandSide::kLeft);
  EXPECT_FLOAT_EQ(hands[0].box.x, 400);
  EXPECT_EQ(hands[1].side, HandSide::kRight);
  EXPECT_FLOAT_EQ(hands[1].box.x, 80);  // The far one, not the duplicate.

  auto one = AssignSides({{cv::Rect2f(400, 100, 30, 30), Gesture::kFive, 0.9f},
                          {cv::Rect2f(420, 110, 30, 30), Gesture::kFive, 0.7f}},
                         640, 50.0f / 800);
  ASSERT_EQ(one.size(), 1u);
  EXPECT_EQ(one[0].side, HandSide::kLeft);  // Image right half.
  EXPECT_FALSE(TokenOf(one).has_value());
}

TEST(AssignSidesTest, TwoReadingsOfOneHandAreOneHand) {
  // A detector reads the diver's left hand both as five and, less sure, as
  // ok: the ok box is that hand again, not the other hand.
  auto hands =
      AssignSides({{cv::Rect2f(400, 100, 30, 30), Gesture::kFive, 0.9f},
                   {cv::Rect2f(402, 101, 29, 30), Gesture::kOk, 0.8f},
                   {cv::Rect2f(80, 100, 30, 30), Gesture::kFive, 0.7f}},
                  640, 50.0f / 800);
  ASSERT_EQ(hands.size(), 2u);
  EXPECT_EQ(hands[0].gesture, Gesture::kFive);
  EXPECT_FLOAT_EQ(hands[0].box.x, 400);
  EXPECT_EQ(hands[1].gesture, Gesture::kFive);
  EXPECT_FLOAT_EQ(hands[1].box.x, 80);
  // Hands of two classes side by side, barely overlapping, are two hands.
  auto close = AssignSides({{cv::Rect2f(300, 100, 30, 30), Gesture::kPic, 0.9f},
                            {cv::Rect2f(325, 100, 30, 30), Gesture::kOk, 0.8f}},
                           640, 50.0f / 800);
  EXPECT_EQ(close.size(), 2u);
}

TEST(AssignSidesTest, NoCandidatesNoHands) {
  EXPECT_TRUE(AssignSides({}, 640, 0.06f).empty());
  EXPECT_FALSE(TokenOf({}).has_value());
}

}  // namespace
}  // namespace diverlink::perception
