// SPDX-License-Identifier: Apache-2.0
//
// Tests of the synthetic hand (sim/hand.h): coverage and clipping contracts,
// that the ten gestures are geometrically distinct the way the recognizer
// needs them (finger counts, ok's hole), the left/right mirror rule, and
// determinism.

#include <array>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "fsm/grammar.h"
#include "gtest/gtest.h"
#include "opencv2/core.hpp"
#include "opencv2/imgproc.hpp"
#include "sim/hand.h"

namespace diverlink::sim {
namespace {

using fsm::Gesture;

constexpr std::array<Gesture, fsm::kGestureCount> kAllGestures = {
    Gesture::kZero, Gesture::kOne,  Gesture::kTwo,  Gesture::kThree,
    Gesture::kFour, Gesture::kFive, Gesture::kLeft, Gesture::kRight,
    Gesture::kPic,  Gesture::kOk,
};

std::string Name(Gesture g) { return fsm::GestureName(g); }

std::string Describe(Gesture g, const HandPose& p) {
  return Name(g) + (p.right_hand ? " right hand" : " left hand") +
         (p.palm_to_camera ? " palm" : " back") +
         " pw=" + std::to_string(p.palm_width) +
         " roll=" + std::to_string(p.roll) + " yaw=" + std::to_string(p.yaw);
}

HandLook Skin() {
  HandLook look;
  look.colour = cv::Vec3f(0.45f, 0.55f, 0.65f);
  return look;
}

HandPose Pose(cv::Point2f wrist, float palm_width, bool right_hand,
              float roll = 0, float yaw = 0, bool palm = true) {
  HandPose p;
  p.wrist = wrist;
  p.palm_width = palm_width;
  p.right_hand = right_hand;
  p.roll = roll;
  p.yaw = yaw;
  p.palm_to_camera = palm;
  return p;
}

// A radiance image with a random background (so that any write shows) and
// an empty mask.
struct Canvas {
  cv::Mat radiance, mask;
  explicit Canvas(cv::Size size, uint32_t seed = 7) {
    radiance.create(size, CV_32FC3);
    cv::RNG rng(seed);
    rng.fill(radiance, cv::RNG::UNIFORM, 0.05, 0.6);
    mask = cv::Mat::zeros(size, CV_8UC1);
  }
};

cv::Mat Render(Gesture g, const HandPose& pose, cv::Size size = {320, 320},
               bool glove = false) {
  Canvas c(size);
  HandLook look = Skin();
  look.glove = glove;
  DrawHand(g, pose, look, 255, c.radiance, c.mask);
  return c.mask;
}

bool SameImage(const cv::Mat& a, const cv::Mat& b) {
  if (a.size() != b.size() || a.type() != b.type()) return false;
  cv::Mat diff;
  cv::absdiff(a, b, diff);
  return cv::countNonZero(diff.reshape(1)) == 0;
}

std::vector<cv::Point> LargestOuterContour(const cv::Mat& mask) {
  std::vector<std::vector<cv::Point>> contours;
  cv::findContours(mask.clone(), contours, cv::RETR_EXTERNAL,
                   cv::CHAIN_APPROX_NONE);
  size_t best = 0;
  for (size_t i = 0; i < contours.size(); ++i) {
    if (cv::contourArea(contours[i]) > cv::contourArea(contours[best])) {
      best = i;
    }
  }
  return contours.empty() ? std::vector<cv::Point>{} : contours[best];
}

// The palm centre: the mask point farthest from the background (the centre
// of the largest inscribed disc, which is in the palm or the fist).
cv::Point2f PalmCentre(const cv::Mat& mask) {
  cv::Mat padded, dist;
  cv::copyMakeBorder(mask, padded, 1, 1, 1, 1, cv::BORDER_CONSTANT, 0);
  cv::distanceTransform(padded, dist, cv::DIST_L2, cv::DIST_MASK_PRECISE);
  cv::Point at;
  cv::minMaxLoc(dist, nullptr, nullptr, nullptr, &at);
  return cv::Point2f(static_cast<float>(at.x - 1),
                     static_cast<float>(at.y - 1));
}

// Extended digits (fingers and thumb), measured on the outer contour: the
// number of separate runs of contour points farther than 0.9 palm widths
// from the palm centre (an extended finger reaches ~1.4, a curled one or the
// palm's corners ~0.6, the gap between two extended fingers dips to the
// knuckle line, ~0.55), ignoring the runs in the direction of the forearm
// (within 60 degrees of the wrist direction, which the test knows from the
// pose's roll). This is robust to spread, size and roll, unlike counting
// convexity defects (which merges touching fingers and splits thick ones).
int ExtendedDigits(const cv::Mat& mask, const HandPose& pose) {
  const std::vector<cv::Point> contour = LargestOuterContour(mask);
  const cv::Point2f c = PalmCentre(mask);
  const cv::Point2f down(-std::sin(pose.roll), std::cos(pose.roll));
  const float threshold = 0.9f * pose.palm_width;
  const size_t n = contour.size();
  std::vector<bool> far(n);
  for (size_t i = 0; i < n; ++i) {
    const cv::Point2f d = cv::Point2f(contour[i]) - c;
    const float len = std::hypot(d.x, d.y);
    far[i] = len > threshold && d.dot(down) < std::cos(CV_PI / 3) * len;
  }
  // Count rising edges around the closed contour.
  int runs = 0;
  for (size_t i = 0; i < n; ++i) {
    if (far[i] && !far[(i + n - 1) % n]) ++runs;
  }
  if (runs == 0 && n > 0 && far[0]) runs = 1;  // All far (cannot happen).
  return runs;
}

bool HasHole(const cv::Mat& mask) {
  std::vector<std::vector<cv::Point>> contours;
  std::vector<cv::Vec4i> hierarchy;
  cv::findContours(mask.clone(), contours, hierarchy, cv::RETR_CCOMP,
                   cv::CHAIN_APPROX_SIMPLE);
  for (const cv::Vec4i& h : hierarchy) {
    if (h[3] >= 0) return true;  // Has a parent: a hole.
  }
  return false;
}

double IoU(const cv::Mat& a, const cv::Mat& b) {
  const double inter = cv::countNonZero(a & b);
  const double uni = cv::countNonZero(a | b);
  return uni > 0 ? inter / uni : 1.0;
}

TEST(SimHandTest, EveryGestureDrawsInsideItsTightBoxAndTouchesNothingElse) {
  const cv::Size size(360, 360);
  for (Gesture g : kAllGestures) {
    for (bool right : {false, true}) {
      for (float pw : {18.f, 40.f, 80.f}) {
        for (float roll : {0.f, 0.5f, -1.2f}) {
          const HandPose pose =
              Pose({180, 220}, pw, right, roll, 0.3f * roll, roll >= 0);
          SCOPED_TRACE(Describe(g, pose));
          Canvas c(size);
          const cv::Mat before = c.radiance.clone();
          constexpr uint8_t kLabel = 77;
          const cv::Rect box =
              DrawHand(g, pose, Skin(), kLabel, c.radiance, c.mask);
          const cv::Mat mine = c.mask == kLabel;
          ASSERT_GT(cv::countNonZero(mine), 0.5 * pw * pw);
          // All hand pixels in the box, and the box tight.
          EXPECT_EQ(cv::countNonZero(mine(box)), cv::countNonZero(mine));
          const cv::Rect tight = cv::boundingRect(mine);
          EXPECT_LE(std::abs(tight.x - box.x), 1);
          EXPECT_LE(std::abs(tight.y - box.y), 1);
          EXPECT_LE(std::abs(tight.br().x - box.br().x), 1);
          EXPECT_LE(std::abs(tight.br().y - box.br().y), 1);
          // Only `label` or untouched 0 in the mask.
          EXPECT_EQ(cv::countNonZero((c.mask != kLabel) & (c.mask != 0)), 0);
          // Radiance changed only on the mask and its 1-px AA border.
          cv::Mat border;
          cv::dilate(mine, border, cv::Mat::ones(3, 3, CV_8U));
          cv::Mat diff;
          cv::absdiff(c.radiance, before, diff);
          cv::Mat changed;
          cv::transform(diff, changed, cv::Matx13f(1, 1, 1));
          const cv::Mat changed_mask = changed > 0;
          EXPECT_EQ(cv::countNonZero(changed_mask & ~border), 0);
          // ... and visibly changed on the hand.
          EXPECT_GT(cv::countNonZero(changed_mask & mine),
                    0.9 * cv::countNonZero(mine));
        }
      }
    }
  }
}

TEST(SimHandTest, RandomPosesKeepTheCoverageContracts) {
  // Tiny, huge, turned and rolled hands, half off the image included.
  cv::RNG rng(1234);
  const cv::Size size(240, 180);
  for (int i = 0; i < 400; ++i) {
    const Gesture g = kAllGestures[rng.uniform(0, fsm::kGestureCount)];
    const HandPose pose =
        Pose({rng.uniform(-60.f, 300.f), rng.uniform(-60.f, 240.f)},
             std::exp(rng.uniform(std::log(2.f), std::log(300.f))),
             rng.uniform(0, 2) == 1, rng.uniform(-3.2f, 3.2f),
             rng.uniform(-1.2f, 1.2f), rng.uniform(0, 2) == 1);
    SCOPED_TRACE(Describe(g, pose));
    Canvas c(size, i);
    const cv::Mat before = c.radiance.clone();
    HandLook look = Skin();
    look.glove = rng.uniform(0, 2) == 1;
    const cv::Rect box = DrawHand(g, pose, look, 1, c.radiance, c.mask);
    const cv::Mat mine = c.mask == 1;
    EXPECT_EQ(cv::boundingRect(mine), box);
    cv::Mat border;
    cv::dilate(mine, border, cv::Mat::ones(3, 3, CV_8U));
    cv::Mat diff;
    cv::absdiff(c.radiance, before, diff);
    cv::Mat changed;
    cv::transform(diff, changed, cv::Matx13f(1, 1, 1));
    EXPECT_EQ(cv::countNonZero((changed > 0) & ~border), 0);
    double lo, hi;
    cv::minMaxLoc(c.radiance.reshape(1), &lo, &hi);
    EXPECT_GE(lo, 0);
    EXPECT_LE(hi, 1);
  }
}

TEST(SimHandTest, GesturesHaveDistinctShapesExceptTheMirroredLeftRightPair) {
  // Hu moments are invariant to reflection except for the sign of I7, so
  // kLeft and kRight (mirror images of each other) are told apart by
  // LeftAndRightThumbsPointTheWayTheRealCropsDo instead.
  constexpr double kMargin = 0.05;  // Measured minimum over pairs: ~0.2.
  for (bool right : {false, true}) {
    for (float pw : {30.f, 60.f}) {
      for (float roll : {0.f, 0.6f}) {
        const HandPose pose = Pose({160, 200}, pw, right, roll);
        std::vector<std::vector<cv::Point>> contours;
        for (Gesture g : kAllGestures) {
          contours.push_back(LargestOuterContour(Render(g, pose)));
        }
        for (int a = 0; a < fsm::kGestureCount; ++a) {
          for (int b = a + 1; b < fsm::kGestureCount; ++b) {
            if (kAllGestures[a] == Gesture::kLeft &&
                kAllGestures[b] == Gesture::kRight) {
              continue;
            }
            EXPECT_GT(cv::matchShapes(contours[a], contours[b],
                                      cv::CONTOURS_MATCH_I1, 0),
                      kMargin)
                << Name(kAllGestures[a]) << " vs " << Name(kAllGestures[b])
                << " at " << Describe(kAllGestures[a], pose);
          }
        }
      }
    }
  }
}

TEST(SimHandTest, ExtendedDigitCountsMatchTheGesture) {
  // zero..five show 0..5; left/right the thumb; pic thumb + index; ok the
  // three fingers above the ring plus the ring's top.
  constexpr std::array<int, fsm::kGestureCount> kDigits = {0, 1, 2, 3, 4,
                                                           5, 1, 1, 2, 4};
  for (Gesture g : kAllGestures) {
    for (bool right : {false, true}) {
      for (bool palm : {true, false}) {
        for (float pw : {30.f, 60.f}) {
          for (float roll : {0.f, 0.4f, -0.4f}) {
            const HandPose pose = Pose({200, 220}, pw, right, roll, 0, palm);
            EXPECT_EQ(ExtendedDigits(Render(g, pose, {400, 400}), pose),
                      kDigits[static_cast<int>(g)])
                << Describe(g, pose);
          }
        }
      }
    }
  }
}

TEST(SimHandTest, OnlyOkHasAHole) {
  for (Gesture g : kAllGestures) {
    for (bool right : {false, true}) {
      for (bool palm : {true, false}) {
        for (bool glove : {false, true}) {
          for (float pw : {30.f, 60.f, 100.f}) {
            for (float yaw : {0.f, 0.4f, -0.4f}) {
              const HandPose pose =
                  Pose({200, 260}, pw, right, 0.3f * yaw, yaw, palm);
              EXPECT_EQ(HasHole(Render(g, pose, {400, 400}, glove)),
                        g == Gesture::kOk)
                  << Describe(g, pose) << (glove ? " glove" : "");
            }
          }
        }
      }
    }
  }
}

TEST(SimHandTest, LeftHandIsTheMirrorOfTheRightHandAtTheMirroredPose) {
  const cv::Size size(300, 300);
  for (Gesture g : kAllGestures) {
    for (bool palm : {true, false}) {
      for (float roll : {0.f, 0.35f, -0.8f}) {
        for (float yaw : {0.f, 0.5f}) {
          const HandPose left =
              Pose({130.3f, 190.6f}, 45, false, roll, yaw, palm);
          HandPose right = left;
          right.right_hand = true;
          right.wrist.x = static_cast<float>(size.width - 1) - left.wrist.x;
          right.roll = -roll;
          right.yaw = -yaw;
          // The mirror swaps the two thumb gestures (their thumb direction
          // is fixed in the image).
          Gesture mirrored = g;
          if (g == Gesture::kLeft) mirrored = Gesture::kRight;
          if (g == Gesture::kRight) mirrored = Gesture::kLeft;
          cv::Mat flipped;
          cv::flip(Render(mirrored, right, size), flipped, 1);
          EXPECT_GT(IoU(Render(g, left, size), flipped), 0.98)
              << Describe(g, left);
        }
      }
    }
  }
}

// kLeft's thumb points to the image's left (-1); flip together with
// kLeftThumbImageDirection in sim/hand.cc.
constexpr float kLeftThumbImageDx = -1;

TEST(SimHandTest, LeftAndRightThumbsPointTheWayTheRealCropsDo) {
  // The authors' labelled crops (shared/data/real/hands d6/u6 = left,
  // d7/u7 = right) point kLeft's thumb to the image's left and kRight's to
  // the image's right, whichever hand shows it and whichever face the pose
  // prefers. The thumb tip is the mask point farthest from the palm centre.
  for (Gesture g : {Gesture::kLeft, Gesture::kRight}) {
    for (bool right : {false, true}) {
      for (bool palm : {true, false}) {
        for (float pw : {25.f, 50.f}) {
          const HandPose pose = Pose({200, 200}, pw, right, 0, 0, palm);
          const cv::Mat mask = Render(g, pose, {400, 400});
          const cv::Point2f c = PalmCentre(mask);
          std::vector<cv::Point> pts;
          cv::findNonZero(mask, pts);
          ASSERT_FALSE(pts.empty());
          cv::Point2f tip = c;
          float best = -1;
          for (const cv::Point& p : pts) {
            const cv::Point2f d = cv::Point2f(p) - c;
            if (d.dot(d) > best) {
              best = d.dot(d);
              tip = cv::Point2f(p);
            }
          }
          const float dx = tip.x - c.x;
          // Sideways, clearly: farther out than the palm is wide.
          EXPECT_GT(std::abs(dx), 0.9f * pw) << Describe(g, pose);
          const float want =
              g == Gesture::kLeft ? kLeftThumbImageDx : -kLeftThumbImageDx;
          EXPECT_GT(dx * want, 0) << Describe(g, pose);
        }
      }
    }
  }
}

TEST(SimHandTest, HandPartlyOutsideIsClippedAndItsBoxClipped) {
  const cv::Size size(200, 150);
  const std::array<cv::Point2f, 6> wrists = {
      {{0, 75}, {199, 75}, {100, 0}, {100, 170}, {-20, -10}, {215, 160}}};
  for (Gesture g : kAllGestures) {
    for (const cv::Point2f& w : wrists) {
      const HandPose pose = Pose(w, 50, true, 0.2f);
      SCOPED_TRACE(Describe(g, pose) + " at " + std::to_string(w.x) + "," +
                   std::to_string(w.y));
      Canvas c(size);
      const cv::Mat before = c.radiance.clone();
      const cv::Rect box = DrawHand(g, pose, Skin(), 9, c.radiance, c.mask);
      const cv::Mat mine = c.mask == 9;
      EXPECT_EQ(box & cv::Rect(cv::Point(), size), box);
      if (box.empty()) {
        EXPECT_EQ(cv::countNonZero(mine), 0);
        continue;
      }
      EXPECT_EQ(cv::boundingRect(mine), box);
      cv::Mat border;
      cv::dilate(mine, border, cv::Mat::ones(3, 3, CV_8U));
      cv::Mat diff;
      cv::absdiff(c.radiance, before, diff);
      cv::Mat changed;
      cv::transform(diff, changed, cv::Matx13f(1, 1, 1));
      EXPECT_EQ(cv::countNonZero((changed > 0) & ~border), 0);
    }
  }
}

TEST(SimHandTest, HandFullyOutsideReturnsEmptyAndLeavesImagesUnchanged) {
  const cv::Size size(200, 150);
  for (const cv::Point2f& w :
       {cv::Point2f(-150, 75), cv::Point2f(400, 75), cv::Point2f(100, -200),
        cv::Point2f(100, 330), cv::Point2f(1e7f, -1e7f)}) {
    for (Gesture g : kAllGestures) {
      Canvas c(size);
      c.mask.setTo(3);
      const cv::Mat radiance = c.radiance.clone();
      const cv::Mat mask = c.mask.clone();
      EXPECT_TRUE(
          DrawHand(g, Pose(w, 50, false, 0.4f), Skin(), 9, c.radiance, c.mask)
              .empty());
      EXPECT_TRUE(SameImage(c.radiance, radiance));
      EXPECT_TRUE(SameImage(c.mask, mask));
    }
  }
}

TEST(SimHandTest, BadImagesOrPosesDrawNothing) {
  Canvas c({100, 100});
  const HandPose ok = Pose({50, 80}, 30, true);
  cv::Mat wrong_type(100, 100, CV_8UC3, cv::Scalar(0));
  cv::Mat small_mask(50, 100, CV_8UC1, cv::Scalar(0));
  cv::Mat empty;
  EXPECT_TRUE(
      DrawHand(Gesture::kFive, ok, Skin(), 1, wrong_type, c.mask).empty());
  EXPECT_TRUE(
      DrawHand(Gesture::kFive, ok, Skin(), 1, c.radiance, small_mask).empty());
  EXPECT_TRUE(DrawHand(Gesture::kFive, ok, Skin(), 1, empty, empty).empty());
  HandPose bad = ok;
  bad.palm_width = 0;
  EXPECT_TRUE(
      DrawHand(Gesture::kFive, bad, Skin(), 1, c.radiance, c.mask).empty());
  bad = ok;
  bad.roll = std::nanf("");
  EXPECT_TRUE(
      DrawHand(Gesture::kFive, bad, Skin(), 1, c.radiance, c.mask).empty());
  EXPECT_TRUE(HandOutline(Gesture::kFive, bad).empty());
  EXPECT_EQ(cv::countNonZero(c.mask), 0);
}

TEST(SimHandTest, SameInputsGiveIdenticalPixels) {
  for (Gesture g : kAllGestures) {
    const HandPose pose = Pose({101.7f, 140.2f}, 43.5f, true, 0.37f, -0.6f);
    Canvas a({220, 200}), b({220, 200});
    const cv::Rect box_a = DrawHand(g, pose, Skin(), 5, a.radiance, a.mask);
    // Unrelated work in between must not matter (no hidden state).
    Canvas other({220, 200});
    DrawHand(Gesture::kOk, Pose({50, 50}, 70, false), Skin(), 1, other.radiance,
             other.mask);
    const cv::Rect box_b = DrawHand(g, pose, Skin(), 5, b.radiance, b.mask);
    EXPECT_EQ(box_a, box_b);
    EXPECT_TRUE(SameImage(a.radiance, b.radiance)) << Name(g);
    EXPECT_TRUE(SameImage(a.mask, b.mask)) << Name(g);
  }
}

TEST(SimHandTest, OutlineAgreesWithTheMaskAndKeepsOkHole) {
  const cv::Size size(320, 320);
  for (Gesture g : kAllGestures) {
    for (bool right : {false, true}) {
      const HandPose pose = Pose({150.4f, 220.8f}, 55, right, -0.3f, 0.2f);
      const auto outline = HandOutline(g, pose);
      ASSERT_FALSE(outline.empty()) << Describe(g, pose);
      // One outer boundary; kOk also its hole.
      EXPECT_EQ(outline.size(), g == Gesture::kOk ? 2u : 1u)
          << Describe(g, pose);
      cv::Mat filled = cv::Mat::zeros(size, CV_8UC1);
      for (size_t i = 0; i < outline.size(); ++i) {
        std::vector<cv::Point> poly;
        for (const cv::Point2f& p : outline[i]) {
          poly.emplace_back(static_cast<int>(std::lround(p.x * 16)),
                            static_cast<int>(std::lround(p.y * 16)));
        }
        const std::vector<std::vector<cv::Point>> polys = {poly};
        cv::fillPoly(filled, polys, cv::Scalar(i == 0 ? 255 : 0), cv::LINE_8,
                     4);
      }
      EXPECT_GT(IoU(filled, Render(g, pose, size)), 0.95) << Describe(g, pose);
    }
  }
}

TEST(SimHandTest, GlovesThickenTheFingers) {
  const HandPose pose = Pose({160, 230}, 50, true);
  const int bare = cv::countNonZero(Render(Gesture::kFive, pose));
  const int gloved = cv::countNonZero(
      Render(Gesture::kFive, pose, {320, 320}, /*glove=*/true));
  EXPECT_GT(gloved, 1.08 * bare);
}

TEST(SimHandTest, LightComesFromAboveAndYawDarkensTheTurnedAwaySide) {
  auto mean_over = [](Gesture g, const HandPose& pose, cv::Rect part) {
    Canvas c({320, 320});
    const cv::Rect box = DrawHand(g, pose, Skin(), 1, c.radiance, c.mask);
    const cv::Rect r(box.x + part.x * box.width / 4,
                     box.y + part.y * box.height / 4,
                     part.width * box.width / 4, part.height * box.height / 4);
    return cv::mean(c.radiance(r), c.mask(r))[0];
  };
  // Top quarter vs bottom quarter of an upright fist (no fingers up).
  const HandPose upright = Pose({160, 230}, 60, true);
  EXPECT_GT(mean_over(Gesture::kZero, upright, {0, 0, 4, 1}),
            mean_over(Gesture::kZero, upright, {0, 3, 4, 1}));
  // Positive yaw turns the image-right edge away: darker on the right.
  const HandPose turned = Pose({160, 230}, 60, true, 0, 0.7f);
  EXPECT_GT(mean_over(Gesture::kZero, turned, {0, 1, 2, 2}),
            mean_over(Gesture::kZero, turned, {2, 1, 2, 2}));
}

TEST(SimHandTest, FingersAreSeparatedByDarkLines) {
  // Across four extended fingers, just above the knuckles: the radiance dips
  // between neighbours, so contours of the shading see separate fingers.
  const HandPose pose = Pose({160, 260}, 60, true);
  Canvas c({320, 320});
  HandLook look = Skin();
  DrawHand(Gesture::kFour, pose, look, 1, c.radiance, c.mask);
  const int y = static_cast<int>(260 - 1.3f * 60);
  int dips = 0;
  bool in_dark = false;
  for (int x = 0; x < 320; ++x) {
    if (!c.mask.at<uint8_t>(y, x)) {
      in_dark = false;
      continue;
    }
    const float v = c.radiance.at<cv::Vec3f>(y, x)[2];
    const bool dark = v < 0.8f * look.colour[2];
    if (dark && !in_dark) ++dips;
    in_dark = dark;
  }
  // Both outer edges and each of the three gaps between the fingers.
  EXPECT_GE(dips, 5);
}

}  // namespace
}  // namespace diverlink::sim
