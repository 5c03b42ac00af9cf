// SPDX-License-Identifier: Apache-2.0
//
// The Kalman box tracker on scripted detections: convergence on a box
// moving at constant velocity, coasting and re-acquisition, the coasting
// bound, crossing divers, class and IoU gating, irregular timestamps,
// boxes that must not invert, ordering and the primary diver, parameters.

#include "perception/box_tracker.h"

#include <cmath>
#include <functional>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace diverlink::perception {
namespace {

using ::testing::HasSubstr;
using ::testing::IsEmpty;
using ::testing::SizeIs;

const cv::Size kImage(640, 480);

absl::Time AtMs(int64_t ms) {
  return absl::UnixEpoch() + absl::Milliseconds(ms);
}

Detection Det(cv::Rect2f box, float confidence = 0.9f,
              ObjectClass object_class = ObjectClass::kDiver) {
  return Detection{box, object_class, confidence};
}

// The largest difference between two boxes' edges.
float EdgeError(const cv::Rect2f& a, const cv::Rect2f& b) {
  return std::max({std::abs(a.x - b.x), std::abs(a.y - b.y),
                   std::abs(a.br().x - b.br().x),
                   std::abs(a.br().y - b.br().y)});
}

// A box at (x, y) of size w x h moving at (vx, vy) pixels per second.
struct Mover {
  float x, y, w, h, vx, vy;
  cv::Rect2f At(double seconds) const {
    return cv::Rect2f(x + static_cast<float>(vx * seconds),
                      y + static_cast<float>(vy * seconds), w, h);
  }
};

// Feeds `frames` frames of one stationary diver at 10 frames/s from
// `start_ms`; returns the last result.
std::vector<Track> Hold(BoxTracker& tracker, const cv::Rect2f& box, int frames,
                        int64_t start_ms = 0) {
  std::vector<Track> out;
  for (int f = 0; f < frames; ++f) {
    out = tracker.Update({Det(box)}, AtMs(start_ms + 100 * f), kImage);
  }
  return out;
}

// The tracker for detections without jitter: these tests follow exact
// movers, so they trust the detector more than the default (set for divers'
// kicking fins) and converge in a few frames.
BoxTrackerParams ExactDetections() {
  BoxTrackerParams p;
  p.measurement_noise = 0.05f;
  return p;
}

TEST(BoxTrackerTest, ConstantVelocityKeepsOneIdAndConverges) {
  const Mover truth{100, 120, 80, 160, 60, -20};
  BoxTracker tracker{BoxTrackerParams()};
  std::mt19937 rng(1);
  std::normal_distribution<float> noise(0, 3);
  double filtered_error = 0, raw_error = 0;
  for (int f = 0; f < 40; ++f) {
    const cv::Rect2f want = truth.At(f * 0.1);
    const cv::Rect2f seen(want.x + noise(rng), want.y + noise(rng),
                          want.width + noise(rng), want.height + noise(rng));
    const std::vector<Track> out =
        tracker.Update({Det(seen)}, AtMs(100 * f), kImage);
    if (f < 2) {  // min_hits = 3
      EXPECT_THAT(out, IsEmpty()) << f;
      continue;
    }
    ASSERT_THAT(out, SizeIs(1)) << f;
    EXPECT_EQ(out[0].id, 1u);
    EXPECT_FALSE(out[0].coasting);
    EXPECT_EQ(out[0].hits, f + 1);
    if (f >= 30) {
      filtered_error += EdgeError(out[0].box, want);
      raw_error += EdgeError(seen, want);
      EXPECT_LT(EdgeError(out[0].box, want), 5.0f) << f;
      EXPECT_NEAR(out[0].velocity.x, 60, 15) << f;
      EXPECT_NEAR(out[0].velocity.y, -20, 15) << f;
    }
  }
  // Filtering: well inside the detector's own jitter.
  EXPECT_LT(filtered_error, 0.7 * raw_error);
}

TEST(BoxTrackerTest, FollowsAChangeOfVelocity) {
  // 2 s right at 60 pixels/s, then 3 s left at 60 pixels/s.
  auto truth = [](int f) {
    const float x = f < 20 ? 100 + 6.0f * f : 220 - 6.0f * (f - 20);
    return cv::Rect2f(x, 150, 80, 120);
  };
  BoxTracker tracker{BoxTrackerParams()};
  std::vector<Track> out;
  for (int f = 0; f < 50; ++f) {
    out = tracker.Update({Det(truth(f))}, AtMs(100 * f), kImage);
  }
  ASSERT_THAT(out, SizeIs(1));
  EXPECT_EQ(out[0].id, 1u);
  EXPECT_NEAR(out[0].velocity.x, -60, 10);
  EXPECT_LT(EdgeError(out[0].box, truth(49)), 2);
}

// A kicking diver: the detected box's height swings by +-50 % at 1.5 Hz
// around a fixed centre. The tracked box must keep the detections' mean
// apparent size, sqrt(area), which the pilot holds at its target. With the
// measurement noise scaled by each detection's own size, the small boxes
// of a kick counted for more than the large ones and the track came out
// 5 % small (the closed loop's robot too close, docs/pilot.md); the
// filter's smoothing alone leaves it about 2 % large.
TEST(BoxTrackerTest, ASwingingBoxKeepsItsMeanSize) {
  BoxTracker tracker{BoxTrackerParams()};
  double tracked_size = 0, detected_size = 0;
  for (int f = 0; f < 100; ++f) {
    const double t = f * 0.1;
    const float h =
        static_cast<float>(160 * (1 + 0.5 * std::sin(2 * M_PI * 1.5 * t)));
    const cv::Rect2f seen(280, 240 - h / 2, 80, h);
    const std::vector<Track> out =
        tracker.Update({Det(seen)}, AtMs(100 * f), kImage);
    if (f < 40) continue;  // Past the start, when the filter settles.
    ASSERT_THAT(out, SizeIs(1)) << f;
    tracked_size += std::sqrt(out[0].box.area());
    detected_size += std::sqrt(seen.area());
  }
  EXPECT_NEAR(tracked_size / detected_size, 1.0, 0.03);
}

TEST(BoxTrackerTest, AFlickeringDetectionIsNeverConfirmed) {
  BoxTracker tracker{BoxTrackerParams()};  // min_hits 3, on consecutive frames
  const cv::Rect2f box(200, 150, 80, 120);
  for (int f = 0; f < 12; ++f) {
    const bool seen = f % 3 != 2;  // Two frames of three.
    EXPECT_THAT(tracker.Update(seen ? std::vector<Detection>{Det(box)}
                                    : std::vector<Detection>{},
                               AtMs(100 * f), kImage),
                IsEmpty())
        << f;
  }
}

TEST(BoxTrackerTest, CoastsAlongTheVelocityAndKeepsItsIdOnReDetection) {
  const Mover truth{100, 200, 60, 120, 50, 0};
  BoxTracker tracker{BoxTrackerParams()};
  int f = 0;
  for (; f < 20; ++f) {
    tracker.Update({Det(truth.At(f * 0.1))}, AtMs(100 * f), kImage);
  }
  float last_x = truth.At((f - 1) * 0.1).x;
  float last_confidence = 0.9f;
  for (int miss = 1; miss <= 5; ++miss, ++f) {
    const std::vector<Track> out = tracker.Update({}, AtMs(100 * f), kImage);
    ASSERT_THAT(out, SizeIs(1)) << miss;
    EXPECT_EQ(out[0].id, 1u);
    EXPECT_TRUE(out[0].coasting);
    EXPECT_EQ(out[0].misses, miss);
    // 5 pixels a frame along x, none along y.
    EXPECT_NEAR(out[0].box.x, truth.At(f * 0.1).x, 1.5f) << miss;
    EXPECT_NEAR(out[0].box.x - last_x, 5, 1) << miss;
    EXPECT_NEAR(out[0].box.y, 200, 1) << miss;
    EXPECT_LT(out[0].confidence, last_confidence);
    last_x = out[0].box.x;
    last_confidence = out[0].confidence;
  }
  const std::vector<Track> out =
      tracker.Update({Det(truth.At(f * 0.1))}, AtMs(100 * f), kImage);
  ASSERT_THAT(out, SizeIs(1));
  EXPECT_EQ(out[0].id, 1u);
  EXPECT_FALSE(out[0].coasting);
  EXPECT_EQ(out[0].misses, 0);
  EXPECT_FLOAT_EQ(out[0].confidence, 0.9f);
}

TEST(BoxTrackerTest, DropsATrackPastTheCoastingBoundAndGivesANewId) {
  BoxTrackerParams params;
  params.max_coast = absl::Seconds(1);
  BoxTracker tracker(params);
  const cv::Rect2f box(200, 150, 80, 120);
  ASSERT_THAT(Hold(tracker, box, 5), SizeIs(1));  // Last hit at 400 ms.
  for (int64_t ms = 500; ms <= 1400; ms += 100) {
    const std::vector<Track> out = tracker.Update({}, AtMs(ms), kImage);
    ASSERT_THAT(out, SizeIs(1)) << ms;
    EXPECT_TRUE(out[0].coasting);
  }
  EXPECT_THAT(tracker.Update({}, AtMs(1500), kImage), IsEmpty());
  const std::vector<Track> out = Hold(tracker, box, 3, 1600);
  ASSERT_THAT(out, SizeIs(1));
  EXPECT_EQ(out[0].id, 2u);
  EXPECT_FALSE(out[0].coasting);
}

TEST(BoxTrackerTest, ReAcquiresAtTheCoastingBound) {
  BoxTracker tracker{BoxTrackerParams()};
  const cv::Rect2f box(200, 150, 80, 120);
  Hold(tracker, box, 5);  // Last hit at 400 ms.
  for (int64_t ms = 500; ms < 1400; ms += 100)
    tracker.Update({}, AtMs(ms), kImage);
  const std::vector<Track> out = tracker.Update({Det(box)}, AtMs(1400), kImage);
  ASSERT_THAT(out, SizeIs(1));
  EXPECT_EQ(out[0].id, 1u);
  EXPECT_FALSE(out[0].coasting);
}

TEST(BoxTrackerTest, TwoDiversCrossingFarApartKeepTheirIds) {
  const Mover top{40, 40, 80, 120, 150, 0};
  const Mover bottom{520, 320, 80, 120, -150, 0};
  BoxTracker tracker{ExactDetections()};
  uint32_t top_id = 0, bottom_id = 0;
  for (int f = 0; f < 30; ++f) {
    const double t = f * 0.1;
    // The detector's order carries no identity.
    std::vector<Detection> dets = {Det(top.At(t)), Det(bottom.At(t))};
    if (f % 2 == 1) std::swap(dets[0], dets[1]);
    const std::vector<Track> out = tracker.Update(dets, AtMs(100 * f), kImage);
    if (f < 2) continue;
    ASSERT_THAT(out, SizeIs(2)) << f;
    for (const Track& track : out) {
      const bool is_top = track.box.y < 240;
      uint32_t& id = is_top ? top_id : bottom_id;
      if (id == 0) id = track.id;
      EXPECT_EQ(track.id, id) << f;
      if (f >= 10) {  // Once the velocities have converged.
        EXPECT_LT(EdgeError(track.box, (is_top ? top : bottom).At(t)), 3) << f;
      }
    }
  }
  EXPECT_NE(top_id, 0u);
  EXPECT_NE(bottom_id, 0u);
  EXPECT_NE(top_id, bottom_id);
}

TEST(BoxTrackerTest, ADetectionOfAnotherClassNeverJoinsADiverTrack) {
  BoxTracker tracker{BoxTrackerParams()};
  const cv::Rect2f box(200, 150, 80, 120);
  ASSERT_THAT(Hold(tracker, box, 3), SizeIs(1));
  std::vector<Track> out;
  for (int f = 3; f < 6; ++f) {
    out = tracker.Update({Det(box, 0.9f, ObjectClass::kRobot)}, AtMs(100 * f),
                         kImage);
    bool diver_seen = false;
    for (const Track& t : out) {
      if (t.object_class != ObjectClass::kDiver) continue;
      diver_seen = true;
      EXPECT_EQ(t.id, 1u);
      EXPECT_TRUE(t.coasting) << f;
    }
    EXPECT_TRUE(diver_seen) << f;
  }
  // The robot has a track of its own.
  ASSERT_THAT(out, SizeIs(2));
  for (const Track& t : out) {
    if (t.object_class == ObjectClass::kRobot) {
      EXPECT_EQ(t.id, 2u);
      EXPECT_FALSE(t.coasting);
    }
  }
}

TEST(BoxTrackerTest, TheIouGateSendsFarDetectionsToNewTracks) {
  BoxTrackerParams params;
  params.min_hits = 1;  // Every new track is reported at once.
  const cv::Rect2f box(100, 100, 100, 100);
  struct Case {
    float dx;  // Shift of the next detection.
    bool joins;
  };
  // IoU (100 - dx) / (100 + dx) against the gate of 0.2.
  for (const Case& c :
       {Case{30, true}, Case{60, true}, Case{75, false}, Case{400, false}}) {
    BoxTracker tracker(params);
    ASSERT_THAT(Hold(tracker, box, 3), SizeIs(1));
    const cv::Rect2f moved(box.x + c.dx, box.y, box.width, box.height);
    const std::vector<Track> out =
        tracker.Update({Det(moved)}, AtMs(300), kImage);
    if (c.joins) {
      ASSERT_THAT(out, SizeIs(1)) << c.dx;
      EXPECT_EQ(out[0].id, 1u);
      EXPECT_FALSE(out[0].coasting);
    } else {
      ASSERT_THAT(out, SizeIs(2)) << c.dx;
      for (const Track& t : out) {
        EXPECT_EQ(t.coasting, t.id == 1) << c.dx;
        if (t.id != 1) {
          EXPECT_EQ(t.id, 2u);
          EXPECT_LT(EdgeError(t.box, moved), 1e-3f);
        }
      }
    }
  }
}

TEST(BoxTrackerTest, IrregularTimestampsPredictTheRightDistance) {
  const Mover truth{50, 200, 60, 120, 100, 0};
  BoxTracker tracker{BoxTrackerParams()};
  const int gaps_ms[] = {30, 100, 45, 200, 70, 33, 150, 90, 60, 120, 10, 250};
  int64_t ms = 0;
  for (int f = 0; f < 30; ++f) {
    ms += gaps_ms[f % 12];
    tracker.Update({Det(truth.At(ms / 1000.0))}, AtMs(ms), kImage);
  }
  // 400 ms without a detection: 40 pixels on.
  ms += 400;
  const std::vector<Track> out = tracker.Update({}, AtMs(ms), kImage);
  ASSERT_THAT(out, SizeIs(1));
  EXPECT_TRUE(out[0].coasting);
  EXPECT_NEAR(out[0].velocity.x, 100, 5);
  EXPECT_LT(EdgeError(out[0].box, truth.At(ms / 1000.0)), 2.5f);
}

TEST(BoxTrackerTest, TimeGoingBackwardsPredictsNothing) {
  BoxTracker tracker{BoxTrackerParams()};
  const Mover truth{100, 200, 60, 120, 100, 0};
  for (int f = 0; f < 10; ++f) {
    tracker.Update({Det(truth.At(f * 0.1))}, AtMs(100 * f), kImage);
  }
  const std::vector<Track> ahead = tracker.Update({}, AtMs(1000), kImage);
  const std::vector<Track> back = tracker.Update({}, AtMs(500), kImage);
  ASSERT_THAT(ahead, SizeIs(1));
  ASSERT_THAT(back, SizeIs(1));
  EXPECT_FLOAT_EQ(back[0].box.x, ahead[0].box.x);
}

TEST(BoxTrackerTest, PredictedBoxesNeverInvertAndStayInTheImage) {
  BoxTracker tracker{BoxTrackerParams()};
  // Both x edges close in at 90 pixels/s each: 200 wide down to 20.
  for (int f = 0; f < 10; ++f) {
    const float inset = 9.0f * f;
    tracker.Update({Det(cv::Rect2f(200 + inset, 100, 200 - 2 * inset, 100))},
                   AtMs(100 * f), kImage);
  }
  for (int f = 10; f < 19; ++f) {
    const std::vector<Track> out = tracker.Update({}, AtMs(100 * f), kImage);
    ASSERT_THAT(out, SizeIs(1)) << f;
    EXPECT_GE(out[0].box.width, 1 - 1e-3f) << f;
    EXPECT_GT(out[0].box.height, 0) << f;
    EXPECT_NEAR(out[0].box.x + out[0].box.width / 2, 300, 3) << f;
  }
}

TEST(BoxTrackerTest, BoxesLeavingTheImageAreClippedThenDropped) {
  const Mover truth{200, 200, 80, 120, 400, 0};  // Towards the right edge.
  BoxTracker tracker{ExactDetections()};
  for (int f = 0; f < 8; ++f) {
    tracker.Update({Det(truth.At(f * 0.1))}, AtMs(100 * f), kImage);
  }
  // Well before the coasting bound (1700 ms).
  bool dropped = false;
  for (int f = 8; f < 17; ++f) {
    const std::vector<Track> out = tracker.Update({}, AtMs(100 * f), kImage);
    if (out.empty()) {
      // Only once the prediction is entirely out of the image.
      EXPECT_GT(truth.At(f * 0.1).x, kImage.width - 10) << f;
      dropped = true;
      break;
    }
    EXPECT_GE(out[0].box.x, 0);
    EXPECT_LE(out[0].box.x + out[0].box.width, kImage.width + 1e-3f) << f;
    EXPECT_GT(out[0].box.width, 0) << f;
  }
  EXPECT_TRUE(dropped);
}

TEST(BoxTrackerTest, MostConfidentFirstAndThePrimaryDiverIsTheOldest) {
  BoxTracker tracker{BoxTrackerParams()};
  const cv::Rect2f old_diver(50, 50, 80, 120), new_diver(300, 50, 80, 120),
      robot(300, 300, 100, 80);
  std::vector<Track> out;
  for (int f = 0; f < 8; ++f) {
    std::vector<Detection> dets = {Det(old_diver, 0.5f),
                                   Det(robot, 0.95f, ObjectClass::kRobot)};
    if (f >= 3) dets.push_back(Det(new_diver, 0.8f));
    out = tracker.Update(dets, AtMs(100 * f), kImage);
  }
  ASSERT_THAT(out, SizeIs(3));
  EXPECT_EQ(out[0].object_class, ObjectClass::kRobot);
  EXPECT_FLOAT_EQ(out[1].confidence, 0.8f);
  EXPECT_FLOAT_EQ(out[2].confidence, 0.5f);
  const std::optional<Track> primary = PrimaryDiver(out);
  ASSERT_TRUE(primary.has_value());
  EXPECT_EQ(primary->id, out[2].id);
  EXPECT_EQ(primary->age, absl::Milliseconds(700));

  EXPECT_FALSE(PrimaryDiver({}).has_value());
  EXPECT_FALSE(PrimaryDiver({out[0]}).has_value());  // The robot only.
}

TEST(BoxTrackerTest, WeakDetectionsContinueTracksButStartNone) {
  BoxTracker tracker{BoxTrackerParams()};  // min_start_confidence 0.3
  const cv::Rect2f box(200, 150, 80, 120), other(450, 150, 80, 120);
  ASSERT_THAT(Hold(tracker, box, 3), SizeIs(1));
  for (int f = 3; f < 8; ++f) {
    const std::vector<Track> out = tracker.Update(
        {Det(box, 0.1f), Det(other, 0.2f)}, AtMs(100 * f), kImage);
    ASSERT_THAT(out, SizeIs(1)) << f;
    EXPECT_EQ(out[0].id, 1u);
    EXPECT_FALSE(out[0].coasting);
    EXPECT_FLOAT_EQ(out[0].confidence, 0.1f);
  }
}

TEST(BoxTrackerTest, MaxTracksKeepsTheMostConfidentNewcomers) {
  BoxTrackerParams params;
  params.max_tracks = 2;
  params.min_hits = 1;
  BoxTracker tracker(params);
  const std::vector<Track> out =
      tracker.Update({Det(cv::Rect2f(10, 10, 50, 50), 0.5f),
                      Det(cv::Rect2f(200, 10, 50, 50), 0.9f),
                      Det(cv::Rect2f(400, 10, 50, 50), 0.7f)},
                     AtMs(0), kImage);
  ASSERT_THAT(out, SizeIs(2));
  EXPECT_FLOAT_EQ(out[0].confidence, 0.9f);
  EXPECT_FLOAT_EQ(out[1].confidence, 0.7f);
}

TEST(BoxTrackerTest, IgnoresEmptyAndNonFiniteDetections) {
  BoxTrackerParams params;
  params.min_hits = 1;
  BoxTracker tracker(params);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THAT(tracker.Update({Det(cv::Rect2f(10, 10, 0, 50)),
                              Det(cv::Rect2f(nan, 10, 50, 50)),
                              Det(cv::Rect2f(10, 10, 50, 50), nan),
                              Det(cv::Rect2f(700, 10, 50, 50))},  // Outside.
                             AtMs(0), kImage),
              IsEmpty());
}

TEST(BoxTrackerTest, ResetForgetsTracksButIdsKeepIncreasing) {
  BoxTracker tracker{BoxTrackerParams()};
  const cv::Rect2f box(200, 150, 80, 120);
  std::vector<Track> out = Hold(tracker, box, 3);
  ASSERT_THAT(out, SizeIs(1));
  EXPECT_EQ(out[0].id, 1u);
  tracker.Reset();
  // A new stream may start its clock over.
  EXPECT_THAT(tracker.Update({Det(box)}, AtMs(0), kImage), IsEmpty());
  EXPECT_THAT(tracker.Update({Det(box)}, AtMs(100), kImage), IsEmpty());
  out = tracker.Update({Det(box)}, AtMs(200), kImage);
  ASSERT_THAT(out, SizeIs(1));
  EXPECT_EQ(out[0].id, 2u);
  EXPECT_EQ(out[0].age, absl::Milliseconds(200));
}

TEST(BoxTrackerTest, ANewImageSizeForgetsTracks) {
  BoxTracker tracker{BoxTrackerParams()};
  const cv::Rect2f box(200, 150, 80, 120);
  ASSERT_THAT(Hold(tracker, box, 3), SizeIs(1));
  EXPECT_THAT(tracker.Update({Det(box)}, AtMs(300), cv::Size(1280, 720)),
              IsEmpty());
}

TEST(BoxTrackerTest, InvalidParamsNameTheField) {
  EXPECT_TRUE(ValidateBoxTrackerParams(BoxTrackerParams()).ok());
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const std::vector<
      std::pair<std::string, std::function<void(BoxTrackerParams&)>>>
      cases = {
          {"process_noise", [](BoxTrackerParams& p) { p.process_noise = 0; }},
          {"measurement_noise",
           [](BoxTrackerParams& p) { p.measurement_noise = -1; }},
          {"initial_velocity_noise",
           [&](BoxTrackerParams& p) { p.initial_velocity_noise = nan; }},
          {"iou_gate", [](BoxTrackerParams& p) { p.iou_gate = 1; }},
          {"max_coast",
           [](BoxTrackerParams& p) { p.max_coast = absl::Seconds(-1); }},
          {"max_coast",
           [](BoxTrackerParams& p) { p.max_coast = absl::InfiniteDuration(); }},
          {"min_hits", [](BoxTrackerParams& p) { p.min_hits = 0; }},
          {"min_start_confidence",
           [](BoxTrackerParams& p) { p.min_start_confidence = 1.5f; }},
          {"max_tracks", [](BoxTrackerParams& p) { p.max_tracks = 0; }},
      };
  for (const auto& [field, spoil] : cases) {
    BoxTrackerParams p;
    spoil(p);
    const absl::Status status = ValidateBoxTrackerParams(p);
    EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << field;
    EXPECT_THAT(std::string(status.message()), HasSubstr(field));
  }
}

}  // namespace
}  // namespace diverlink::perception
