// SPDX-License-Identifier: Apache-2.0
//
// The MDPM tracker: the p-best Viterbi against brute force over all M^T
// sequences, the DFT band bins for several frame rates, synthetic flicker
// at 1.5 Hz (a diver) and 4 Hz (not one), relative evidence and the box
// spread.

#include "perception/mdpm.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "opencv2/imgproc.hpp"

namespace diverlink::perception {
namespace {

using ::testing::ElementsAre;
using ::testing::IsEmpty;

// Log-probability of one sequence under MDPM's model, computed directly.
float SequenceLogProb(const std::vector<int>& seq,
                      const std::vector<std::vector<float>>& evidence,
                      const std::vector<cv::Point2f>& centres, float radius) {
  const int m = static_cast<int>(centres.size());
  float spacing = 1e9f;
  for (int a = 0; a < m; ++a) {
    for (int b = 0; b < m; ++b) {
      const float d = static_cast<float>(cv::norm(centres[a] - centres[b]));
      if (d > 0) spacing = std::min(spacing, d);
    }
  }
  // One normaliser for every source: the largest sum over kept targets.
  auto weight = [&](int a, int c) {
    const float d = static_cast<float>(cv::norm(centres[a] - centres[c]));
    if (radius > 0 && d > radius + 1e-3f) return -1.0f;
    return 1.0f / std::max(d, 0.5f * spacing);
  };
  float z = 0;
  for (int a = 0; a < m; ++a) {
    float sum = 0;
    for (int c = 0; c < m; ++c) sum += std::max(0.0f, weight(a, c));
    z = std::max(z, sum);
  }
  auto trans = [&](int a, int b) {
    const float w = weight(a, b);
    return w < 0 ? -INFINITY : std::log(w / z);
  };
  float lp = std::log(evidence[0][seq[0]]);
  for (size_t t = 1; t < seq.size(); ++t) {
    lp += trans(seq[t - 1], seq[t]) + std::log(evidence[t][seq[t]]);
  }
  return lp;
}

void ExpectMatchesBruteForce(int m, int frames, int pool, float radius,
                             uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::vector<cv::Point2f> centres;
  std::uniform_real_distribution<float> coord(0, 100);
  for (int i = 0; i < m; ++i) centres.emplace_back(coord(rng), coord(rng));
  std::vector<std::vector<float>> evidence(frames, std::vector<float>(m));
  std::uniform_real_distribution<float> prob(0.05f, 0.95f);
  for (auto& row : evidence) {
    for (float& e : row) e = prob(rng);
  }
  // All m^frames sequences.
  std::vector<float> all;
  std::vector<int> seq(frames, 0);
  while (true) {
    all.push_back(SequenceLogProb(seq, evidence, centres, radius));
    int t = frames - 1;
    while (t >= 0 && ++seq[t] == m) seq[t--] = 0;
    if (t < 0) break;
  }
  std::sort(all.begin(), all.end(), std::greater<float>());
  const std::vector<ScoredPath> best =
      BestPaths(evidence, centres, pool, radius);
  ASSERT_EQ(best.size(), static_cast<size_t>(pool));
  for (int i = 0; i < pool; ++i) {
    EXPECT_NEAR(best[i].log_prob, all[i], 1e-3)
        << "rank " << i << " seed " << seed;
    // The path's own probability is what it claims.
    EXPECT_NEAR(SequenceLogProb(best[i].windows, evidence, centres, radius),
                best[i].log_prob, 1e-3);
  }
  // Distinct paths.
  for (int i = 0; i < pool; ++i) {
    for (int j = i + 1; j < pool; ++j)
      EXPECT_NE(best[i].windows, best[j].windows);
  }
}

TEST(MdpmTest, BestPathsAreTheTrueTopPByBruteForce) {
  for (uint64_t seed = 1; seed <= 6; ++seed) {
    ExpectMatchesBruteForce(/*m=*/4, /*frames=*/5, /*pool=*/6, /*radius=*/0,
                            seed);
    ExpectMatchesBruteForce(/*m=*/5, /*frames=*/4, /*pool=*/10, /*radius=*/0,
                            seed + 10);
  }
}

TEST(MdpmTest, CutNeighbourhoodIsStillExactForItsModel) {
  for (uint64_t seed = 1; seed <= 4; ++seed) {
    ExpectMatchesBruteForce(/*m=*/6, /*frames=*/4, /*pool=*/5, /*radius=*/45,
                            seed);
  }
}

TEST(MdpmTest, HintsSpeedTheSearchButNeverChangeIt) {
  std::mt19937_64 rng(77);
  std::vector<cv::Point2f> centres;
  for (int y = 0; y < 6; ++y) {
    for (int x = 0; x < 8; ++x)
      centres.emplace_back(30.0f * x + 15, 30.0f * y + 15);
  }
  std::bernoulli_distribution in_range(0.2);
  for (int trial = 0; trial < 30; ++trial) {
    std::vector<std::vector<float>> evidence(
        10, std::vector<float>(centres.size()));
    for (auto& row : evidence) {
      for (float& e : row) e = in_range(rng) ? 0.9f : 0.1f;
    }
    PathSearch search(centres, 5, 95);
    std::vector<ScoredPath> plain, hinted;
    search.Run(evidence, plain, {});
    // Good hints (the answer itself, shifted) and random ones.
    std::vector<std::vector<int>> hints;
    for (const ScoredPath& p : plain) hints.push_back(p.windows);
    std::uniform_int_distribution<int> any(
        0, static_cast<int>(centres.size()) - 1);
    for (int i = 0; i < 5; ++i) {
      std::vector<int> h(10, any(rng));
      hints.push_back(h);
    }
    search.Run(evidence, hinted, hints);
    ASSERT_EQ(plain.size(), hinted.size());
    for (size_t i = 0; i < plain.size(); ++i) {
      EXPECT_NEAR(plain[i].log_prob, hinted[i].log_prob, 1e-4) << trial;
    }
  }
}

// Last frame's paths slid by one frame often coincide: p copies of the
// best path are one hint, not p, or the bound would be the best path's own
// score and prune the second best.
TEST(MdpmTest, DuplicateHintsCountOnce) {
  std::vector<cv::Point2f> centres;
  for (int x = 0; x < 6; ++x) centres.emplace_back(30.0f * x + 15, 15);
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<float> prob(0.05f, 0.95f);
  for (int trial = 0; trial < 20; ++trial) {
    std::vector<std::vector<float>> evidence(
        6, std::vector<float>(centres.size()));
    for (auto& row : evidence) {
      for (float& e : row) e = prob(rng);
    }
    PathSearch search(centres, 4, 0);
    std::vector<ScoredPath> plain, hinted;
    search.Run(evidence, plain, {});
    ASSERT_EQ(plain.size(), 4u);
    const std::vector<std::vector<int>> hints(4, plain[0].windows);
    search.Run(evidence, hinted, hints);
    ASSERT_EQ(hinted.size(), plain.size()) << trial;
    for (size_t i = 0; i < plain.size(); ++i)
      EXPECT_NEAR(plain[i].log_prob, hinted[i].log_prob, 1e-4) << trial;
  }
}

TEST(MdpmTest, CornerWindowsAreNotFavouredOverInteriorOnes) {
  // A 5x5 grid with the same evidence everywhere: staying put must be as
  // likely in a corner as in the middle.
  std::vector<cv::Point2f> centres;
  for (int y = 0; y < 5; ++y) {
    for (int x = 0; x < 5; ++x)
      centres.emplace_back(30.0f * x + 15, 30.0f * y + 15);
  }
  const std::vector<std::vector<float>> evidence(6,
                                                 std::vector<float>(25, 0.5f));
  PathSearch search(centres, 1, 95);
  const float corner = search.Score(std::vector<int>(6, 0), evidence);
  const float middle = search.Score(std::vector<int>(6, 12), evidence);
  EXPECT_NEAR(corner, middle, 1e-4);
}

TEST(MdpmTest, WindowToItselfIsAFiniteTransition) {
  // Two windows at the same place: distance 0 must not give infinity.
  const std::vector<cv::Point2f> centres = {{0, 0}, {0, 0}, {10, 0}};
  const std::vector<std::vector<float>> evidence(3, {0.9f, 0.1f, 0.1f});
  const std::vector<ScoredPath> best = BestPaths(evidence, centres, 1, 0);
  ASSERT_EQ(best.size(), 1u);
  EXPECT_TRUE(std::isfinite(best[0].log_prob));
  EXPECT_THAT(best[0].windows, ElementsAre(0, 0, 0));
}

TEST(MdpmTest, BandBinsFollowTheFrameRate) {
  EXPECT_THAT(BandBins(15, 10.0, 1, 2), ElementsAre(2, 3));  // 1.33, 2.00 Hz
  EXPECT_THAT(BandBins(15, 15.0, 1, 2), ElementsAre(1, 2));  // 1, 2 Hz
  EXPECT_THAT(BandBins(15, 30.0, 1, 2), ElementsAre(1));     // 2 Hz
  EXPECT_THAT(BandBins(15, 5.0, 1, 2),
              ElementsAre(3, 4, 5, 6));              // 1-2 Hz in 1/3 Hz
  EXPECT_THAT(BandBins(15, 60.0, 1, 2), IsEmpty());  // 4 Hz per bin
}

TEST(MdpmTest, InvalidParamsAreNamed) {
  MdpmParams p;
  p.slide_frames = 2;
  EXPECT_THAT(std::string(ValidateMdpmParams(p).message()),
              ::testing::HasSubstr("slide_frames"));
  p = MdpmParams();
  p.band_low_hz = 3;
  EXPECT_FALSE(ValidateMdpmParams(p).ok());
  EXPECT_TRUE(ValidateMdpmParams(MdpmParams()).ok());
  p = MdpmParams();
  p.min_departure = 0;
  EXPECT_THAT(std::string(ValidateMdpmParams(p).message()),
              ::testing::HasSubstr("min_departure"));
  p = MdpmParams();
  p.box_spread = -1;
  EXPECT_THAT(std::string(ValidateMdpmParams(p).message()),
              ::testing::HasSubstr("box_spread"));
  EXPECT_FALSE(FlipperColourPreset("pink").ok());
  EXPECT_TRUE(FlipperColourPreset("yellow").ok());
}

// Frames of a bright background with a dark 60x60 blob at `centre`, its
// intensity swinging between 15 and 65 at `hz`; optionally drifting right.
cv::Mat BlobFrame(int frame, double fps, double hz, cv::Point centre,
                  int drift_px_per_frame = 0) {
  cv::Mat img(480, 640, CV_8UC3, cv::Scalar(160, 150, 140));
  const double level = 40 + 25 * std::sin(2 * M_PI * hz * frame / fps);
  const cv::Point c = centre + cv::Point(drift_px_per_frame * frame, 0);
  cv::rectangle(img, cv::Rect(c.x - 30, c.y - 30, 60, 60),
                cv::Scalar::all(level), cv::FILLED);
  return img;
}

int Detections(double hz, std::vector<MdpmDetection>* found = nullptr,
               int drift = 0, bool flicker = true) {
  MdpmTracker tracker{MdpmParams()};
  const double fps = 10;
  int count = 0;
  for (int f = 0; f < 60; ++f) {
    const cv::Mat img = flicker ? BlobFrame(f, fps, hz, {300, 240}, drift)
                                : BlobFrame(0, fps, hz, {300, 240}, drift);
    auto d = tracker.Process(
        img, absl::FromUnixMillis(static_cast<int64_t>(f * 100)));
    if (f < 14) {
      EXPECT_FALSE(d.has_value()) << "detected before T frames, frame " << f;
    }
    if (d) {
      ++count;
      if (found) found->push_back(*d);
    }
  }
  return count;
}

TEST(MdpmTest, BlobFlickeringAtOneAndAHalfHertzIsADiver) {
  std::vector<MdpmDetection> found;
  const int n = Detections(1.5, &found);
  EXPECT_GE(n, 40);  // Of the 46 frames after bootstrapping.
  ASSERT_FALSE(found.empty());
  const MdpmDetection& d = found.back();
  // On the blob (270-330, 210-270).
  const cv::Point2f centre(d.box.x + d.box.width * 0.5f,
                           d.box.y + d.box.height * 0.5f);
  EXPECT_LT(cv::norm(centre - cv::Point2f(300, 240)), 30) << d.box;
  EXPECT_LE(d.box.width, 120);
  EXPECT_GE(d.frequency_hz, 1.0f);
  EXPECT_LE(d.frequency_hz, 2.0f);
  EXPECT_GT(d.confidence, 0.5f);
  EXPECT_EQ(d.windows.size(), 15u);
  EXPECT_EQ(d.spectrum.size(), 8u);
  EXPECT_NEAR(d.bin_hz, 10.0 / 15, 1e-3);
}

TEST(MdpmTest, MovingFlickerIsFollowed) {
  std::vector<MdpmDetection> found;
  EXPECT_GE(Detections(1.5, &found, /*drift=*/4), 35);
  ASSERT_FALSE(found.empty());
  // After 59 frames the blob's centre is at x = 300 + 4 * 59 = 536.
  EXPECT_GT(found.back().box.x + found.back().box.width, 500);
}

TEST(MdpmTest, FlickerOutsideTheBandOrNoneIsNotADiver) {
  EXPECT_EQ(Detections(4.0), 0) << "4 Hz";
  EXPECT_EQ(Detections(0.3), 0) << "0.3 Hz";
  EXPECT_EQ(Detections(1.5, nullptr, 0, /*flicker=*/false), 0) << "steady";
}

// A mid-grey scene with a static dark patch inside the default range R
// (0-70) and a bright 60x60 blob at (420, 300) swinging between 170 and
// 230 at `hz` (none when 0), or `bar_px` wide instead.
cv::Mat PatchAndBrightBlob(int frame, double fps, double hz, int bar_px = 60) {
  cv::Mat img(480, 640, CV_8UC3, cv::Scalar::all(140));
  cv::rectangle(img, cv::Rect(20, 20, 200, 150), cv::Scalar::all(30),
                cv::FILLED);
  const double level =
      hz > 0 ? 200 + 30 * std::sin(2 * M_PI * hz * frame / fps) : 200;
  cv::rectangle(img, cv::Rect(420 - bar_px / 2, 270, bar_px, 60),
                cv::Scalar::all(level), cv::FILLED);
  return img;
}

std::vector<MdpmDetection> TrackBlob(const MdpmParams& params, double hz,
                                     int bar_px = 60) {
  MdpmTracker tracker(params);
  std::vector<MdpmDetection> found;
  for (int f = 0; f < 60; ++f) {
    auto d = tracker.Process(PatchAndBrightBlob(f, 10, hz, bar_px),
                             absl::FromUnixMillis(f * 100));
    if (d) found.push_back(*d);
  }
  return found;
}

MdpmParams Relative() {
  MdpmParams p;
  p.relative = true;
  return p;
}

TEST(MdpmTest, AbsoluteEvidenceSettlesOnTheStaticPatchInRange) {
  // The reason for relative evidence: the paths keep to the dark patch,
  // which never flutters, and the bright flicker is never inspected.
  EXPECT_THAT(TrackBlob(MdpmParams(), 1.5), IsEmpty());
}

TEST(MdpmTest, RelativeEvidenceFindsTheFlutterWhateverItsLevel) {
  const std::vector<MdpmDetection> found = TrackBlob(Relative(), 1.5);
  EXPECT_GE(found.size(), 40u);  // Of the 46 frames after bootstrapping.
  ASSERT_FALSE(found.empty());
  const MdpmDetection& d = found.back();
  const cv::Point2f centre(d.box.x + d.box.width * 0.5f,
                           d.box.y + d.box.height * 0.5f);
  EXPECT_LT(cv::norm(centre - cv::Point2f(420, 300)), 30) << d.box;
  // The values are departures from the windows' running means, not levels
  // near 200.
  for (float v : d.values) EXPECT_LT(std::abs(v), 60) << v;
}

TEST(MdpmTest, RelativeEvidenceIgnoresASteadySceneAndOutOfBandFlicker) {
  EXPECT_THAT(TrackBlob(Relative(), 0), IsEmpty()) << "steady";
  EXPECT_THAT(TrackBlob(Relative(), 4.0), IsEmpty()) << "4 Hz";
  EXPECT_THAT(TrackBlob(Relative(), 0.3), IsEmpty()) << "0.3 Hz";
}

TEST(MdpmTest, BoxSpreadCoversTheNewestInRangeWindowsUpToItsReach) {
  // A 240 px wide, two-window high bar flickering as one: the trajectory
  // keeps to one of its windows; the spread takes the bar's other windows
  // in the newest frame, but no more than box_spread windows from the
  // trajectory's end.
  MdpmParams p = Relative();
  const std::vector<MdpmDetection> plain = TrackBlob(p, 1.5, 240);
  p.box_spread = 2;
  const std::vector<MdpmDetection> spread = TrackBlob(p, 1.5, 240);
  ASSERT_FALSE(plain.empty());
  ASSERT_FALSE(spread.empty());
  int plain_widest = 0, widest = 0;
  for (const MdpmDetection& d : plain)
    plain_widest = std::max(plain_widest, d.box.width);
  for (const MdpmDetection& d : spread) {
    // Frames whose newest value sits near the windows' means have no
    // newest in-range window to spread from.
    widest = std::max(widest, d.box.width);
    EXPECT_LE(d.box.width, 5 * 30) << d.box;
    EXPECT_GE(d.box.x, 420 - 120 - 30) << d.box;
    EXPECT_LE(d.box.x + d.box.width, 420 + 120 + 30) << d.box;
  }
  EXPECT_EQ(plain_widest, 30);
  EXPECT_GE(widest, 3 * 30);
}

TEST(MdpmTest, FrameSizeChangeRestartsTheSlide) {
  MdpmTracker tracker{MdpmParams()};
  for (int f = 0; f < 20; ++f) {
    tracker.Process(BlobFrame(f, 10, 1.5, {300, 240}),
                    absl::FromUnixMillis(f * 100));
  }
  cv::Mat small;
  cv::resize(BlobFrame(20, 10, 1.5, {300, 240}), small, cv::Size(320, 240));
  EXPECT_FALSE(tracker.Process(small, absl::FromUnixMillis(2000)).has_value());
  EXPECT_EQ(tracker.grid(), cv::Size(21, 16));
}

// A frame far taller than 4:3 (a client may send any shape up to the
// server's 4096 x 4096) gets no more windows than 640x480 does: scaled by
// its width alone, 160x4096 with 10 px windows made 40,960, past the 16-bit
// window index, and a trajectory through the bottom fifth read outside the
// search's table.
TEST(MdpmTest, ATallFrameGetsNoMoreWindowsThan640x480) {
  MdpmParams params;
  params.window_px = 10;
  MdpmTracker tracker{params};
  for (int f = 0; f < 20; ++f) {
    cv::Mat tall(4096, 160, CV_8UC3, cv::Scalar(160, 150, 140));
    const double level = 40 + 25 * std::sin(2 * M_PI * 1.5 * f / 10);
    tall.rowRange(3600, 4000).setTo(cv::Scalar::all(level));
    tracker.Process(tall, absl::FromUnixMillis(f * 100));
  }
  EXPECT_LE(tracker.grid().area(), (640 / 10) * (480 / 10));
  EXPECT_GE(tracker.grid().area(), 1);
}

}  // namespace
}  // namespace diverlink::perception
