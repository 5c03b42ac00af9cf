// SPDX-License-Identifier: Apache-2.0

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <functional>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include "gtest/gtest.h"
#include "opencv2/core.hpp"
#include "opencv2/imgproc.hpp"
#include "sim/texture.h"

namespace diverlink::sim {
namespace {

// --- Helpers ---------------------------------------------------------------

// Mean absolute difference (over pixels and channels) between columns a and b.
double ColumnDiff(const cv::Mat& m, int a, int b) {
  cv::Mat d;
  cv::absdiff(m.col(a), m.col(b), d);
  return cv::sum(d).dot(cv::Scalar::all(1)) /
         (static_cast<double>(m.rows) * m.channels());
}

// Seam check along x: the wrap-around difference (last column vs first),
// the typical difference between neighbouring columns next to the seam (two
// pairs on each side: features that cross the seam cross them too, so they
// are the fair comparison), and the mean over all neighbouring columns.
struct Seam {
  double wrap;
  double near;
  double inside;
};

Seam ColumnSeam(const cv::Mat& m) {
  const int n = m.cols;
  double inside = 0.0;
  for (int x = 0; x + 1 < n; ++x) inside += ColumnDiff(m, x, x + 1);
  const double near =
      (ColumnDiff(m, n - 3, n - 2) + ColumnDiff(m, n - 2, n - 1) +
       ColumnDiff(m, 0, 1) + ColumnDiff(m, 1, 2)) /
      4.0;
  return {ColumnDiff(m, n - 1, 0), near, inside / (n - 1)};
}

// True if m continues across its left/right and top/bottom edges: the
// wrap-around differences are no larger than typical neighbour differences.
::testing::AssertionResult IsTileable(const cv::Mat& m) {
  const Seam x = ColumnSeam(m);
  const Seam y = ColumnSeam(m.t());
  // 1.5: one pair of columns varies a little around the local typical
  // difference; a discontinuity differs many times more.
  if (x.wrap <= 1.5 * x.near && y.wrap <= 1.5 * y.near) {
    return ::testing::AssertionSuccess();
  }
  return ::testing::AssertionFailure()
         << "seam x " << x.wrap << " vs near " << x.near << " (mean "
         << x.inside << "), seam y " << y.wrap << " vs near " << y.near
         << " (mean " << y.inside << ")";
}

bool SameBytes(const cv::Mat& a, const cv::Mat& b) {
  if (a.size() != b.size() || a.type() != b.type()) return false;
  for (int y = 0; y < a.rows; ++y) {
    if (std::memcmp(a.ptr(y), b.ptr(y), a.cols * a.elemSize()) != 0) {
      return false;
    }
  }
  return true;
}

double MeanAbsDiff(const cv::Mat& a, const cv::Mat& b) {
  cv::Mat d;
  cv::absdiff(a, b, d);
  return cv::sum(d).dot(cv::Scalar::all(1)) /
         (static_cast<double>(d.total()) * d.channels());
}

cv::Mat Gray(const cv::Mat& bgr) {
  cv::Mat g;
  cv::cvtColor(bgr, g, cv::COLOR_BGR2GRAY);
  return g;
}

// Mean of each column (CV_32FC1 in, one value per column).
std::vector<double> ColumnProfile(const cv::Mat& gray) {
  cv::Mat p;
  cv::reduce(gray, p, 0, cv::REDUCE_AVG, CV_64F);
  return std::vector<double>(p.ptr<double>(0), p.ptr<double>(0) + p.cols);
}

// Runs of consecutive entries below `threshold`, treating the profile as
// circular: {start, length} per run.
std::vector<std::pair<int, int>> DarkRuns(const std::vector<double>& p,
                                          double threshold) {
  const int n = static_cast<int>(p.size());
  int start = 0;
  while (start < n && p[start] < threshold) ++start;  // Begin outside a run.
  std::vector<std::pair<int, int>> runs;
  if (start == n) return {{0, n}};
  for (int k = 0; k < n; ++k) {
    const int i = (start + k) % n;
    if (p[i] < threshold) {
      if (runs.empty() || (runs.back().first + runs.back().second) % n != i) {
        runs.push_back({i, 0});
      }
      ++runs.back().second;
    }
  }
  return runs;
}

// --- All textures ----------------------------------------------------------

struct TextureCase {
  const char* name;
  std::function<Texture(uint64_t)> make;
};

const TextureCase kTextures[] = {
    {"PoolFloor", [](uint64_t s) { return PoolFloor(s); }},
    {"PoolFloorNarrowLanes",
     [](uint64_t s) { return PoolFloor(s, 2.0f, 0.2f); }},
    {"PoolFloorOddTiles", [](uint64_t s) { return PoolFloor(s, 2.3f, 0.3f); }},
    {"PoolWall", PoolWall},
    {"Sand", Sand},
    {"Rock", Rock},
    {"Coral", Coral},
    {"SurfaceFromBelow", SurfaceFromBelow},
};

class EveryTexture : public ::testing::TestWithParam<TextureCase> {};

TEST_P(EveryTexture, IsFloatBgrInUnitRangeWithAPhysicalScale) {
  const Texture t = GetParam().make(1);
  ASSERT_FALSE(t.colour.empty());
  EXPECT_EQ(t.colour.type(), CV_32FC3);
  EXPECT_GE(t.colour.rows, 256);
  EXPECT_GE(t.colour.cols, 256);
  EXPECT_LE(t.colour.rows, 1024);
  EXPECT_LE(t.colour.cols, 1024);
  EXPECT_TRUE(
      cv::checkRange(t.colour, /*quiet=*/true, nullptr, 0.0, 1.0 + 1e-6))
      << "values outside [0,1] or not finite";
  EXPECT_GT(t.metres_per_pixel, 0.001f);
  EXPECT_LT(t.metres_per_pixel, 0.05f);
}

TEST_P(EveryTexture, SidesArePowersOfTwoSoMipLevelsStayPeriodic) {
  const Texture t = GetParam().make(1);
  EXPECT_EQ(t.colour.rows & (t.colour.rows - 1), 0) << t.colour.rows;
  EXPECT_EQ(t.colour.cols & (t.colour.cols - 1), 0) << t.colour.cols;
}

TEST_P(EveryTexture, IsTileable) {
  for (uint64_t seed : {1u, 2u, 3u}) {
    const Texture t = GetParam().make(seed);
    EXPECT_TRUE(IsTileable(t.colour)) << "seed " << seed;
  }
}

TEST_P(EveryTexture, SameSeedGivesIdenticalBytes) {
  const Texture a = GetParam().make(42);
  const Texture b = GetParam().make(42);
  EXPECT_TRUE(SameBytes(a.colour, b.colour));
  EXPECT_EQ(a.metres_per_pixel, b.metres_per_pixel);
}

TEST_P(EveryTexture, DifferentSeedsGiveDifferentTextures) {
  const Texture a = GetParam().make(1);
  const Texture b = GetParam().make(2);
  ASSERT_EQ(a.colour.size(), b.colour.size());
  EXPECT_GT(MeanAbsDiff(a.colour, b.colour), 0.005);
}

std::string TextureName(const ::testing::TestParamInfo<TextureCase>& param) {
  return param.param.name;
}

INSTANTIATE_TEST_SUITE_P(Textures, EveryTexture, ::testing::ValuesIn(kTextures),
                         TextureName);

// The seam check itself: it must reject an image that is not periodic.
TEST(IsTileableHelper, RejectsAGradient) {
  cv::Mat ramp(64, 64, CV_32FC3);
  for (int y = 0; y < 64; ++y) {
    for (int x = 0; x < 64; ++x) {
      ramp.at<cv::Vec3f>(y, x) = cv::Vec3f::all((x + y) / 128.0f);
    }
  }
  EXPECT_FALSE(IsTileable(ramp));
}

TEST(IsTileableHelper, RejectsACropOfPeriodicNoise) {
  // Periodic at 256 px, so not at 200.
  const cv::Mat crop = TileableNoise(1, 256, 64, 4)(cv::Rect(0, 0, 200, 200));
  EXPECT_FALSE(IsTileable(crop));
  EXPECT_TRUE(IsTileable(TileableNoise(1, 256, 64, 4)));
}

// --- Pool floor ------------------------------------------------------------

TEST(PoolFloor, PeriodIsTheLaneSpacing) {
  for (const auto& [lane, tile] :
       {std::pair{2.5f, 0.25f}, {2.0f, 0.2f}, {2.3f, 0.3f}}) {
    const Texture t = PoolFloor(7, lane, tile);
    EXPECT_NEAR(t.colour.cols * t.metres_per_pixel, lane, 1e-3)
        << lane << " / " << tile;
    EXPECT_NEAR(t.colour.rows * t.metres_per_pixel, lane, 1e-3);
  }
}

TEST(PoolFloor, HasOneDarkLaneLinePerPeriodRunningVertically) {
  struct Case {
    float lane, tile;
    double width;  // Expected lane line width, metres.
  };
  for (const Case& c : {Case{2.5f, 0.25f, 0.25},    // One tile column.
                        Case{2.0f, 0.2f, 0.2},      // One (smaller) tile.
                        Case{2.5f, 0.125f, 0.25},   // Two tile columns.
                        Case{3.0f, 0.5f, 0.25}}) {  // A stripe.
    const Texture t = PoolFloor(3, c.lane, c.tile);
    const std::vector<double> columns = ColumnProfile(Gray(t.colour));
    const auto runs = DarkRuns(columns, 0.35);
    ASSERT_EQ(runs.size(), 1u) << c.lane << " " << c.tile;
    // Give or take the grout on either side.
    EXPECT_NEAR(runs[0].second * t.metres_per_pixel, c.width, 0.02)
        << c.lane << " " << c.tile;
    // Lines run along the vertical axis: every row is equally bright overall.
    const std::vector<double> rows = ColumnProfile(Gray(t.colour).t());
    for (double r : rows) EXPECT_GT(r, 0.5);

    // Tiled twice, the minima are lane_spacing_m / metres_per_pixel apart.
    cv::Mat twice;
    cv::hconcat(Gray(t.colour), Gray(t.colour), twice);
    const auto twice_runs = DarkRuns(ColumnProfile(twice), 0.35);
    ASSERT_EQ(twice_runs.size(), 2u);
    const double spacing_px =
        std::abs(twice_runs[1].first - twice_runs[0].first);
    EXPECT_NEAR(spacing_px * t.metres_per_pixel, c.lane, 1e-3);
  }
}

TEST(PoolFloor, LaneLineIsDarkAndTilesAreNearWhite) {
  const Texture t = PoolFloor(5);
  const std::vector<double> columns = ColumnProfile(Gray(t.colour));
  const auto runs = DarkRuns(columns, 0.35);
  ASSERT_EQ(runs.size(), 1u);
  const int lane_centre = runs[0].first + runs[0].second / 2;
  const cv::Scalar lane = cv::mean(t.colour.col(lane_centre));
  const cv::Scalar tiles =
      cv::mean(t.colour.col((lane_centre + t.colour.cols / 2) % t.colour.cols));
  EXPECT_LT(lane[0] + lane[1] + lane[2], 0.6);  // Near black / dark blue.
  EXPECT_GE(lane[0], lane[2]);                  // Bluish rather than red.
  for (int c = 0; c < 3; ++c) EXPECT_GT(tiles[c], 0.65) << c;
}

TEST(PoolFloor, GroutLinesAtTheTilePeriod) {
  for (const auto& [lane, tile] : {std::pair{2.5f, 0.25f}, {2.0f, 0.2f}}) {
    const Texture t = PoolFloor(11, lane, tile);
    const double tile_px = tile / t.metres_per_pixel;
    const int tiles = static_cast<int>(std::lround(lane / tile));
    const cv::Mat gray = Gray(t.colour);
    // Rows: average over all columns (the lane line darkens every row alike).
    const std::vector<double> rows = ColumnProfile(gray.t());
    // Columns: average over rows, away from the lane line.
    const std::vector<double> cols = ColumnProfile(gray);
    for (int k = 0; k < tiles; ++k) {
      const int edge = static_cast<int>(std::lround(k * tile_px)) % gray.rows;
      const int centre =
          static_cast<int>(std::lround((k + 0.5) * tile_px)) % gray.rows;
      // The edge row (or its neighbour: grout straddles pixel boundaries) is
      // clearly darker than the middle of the tile.
      const double edge_row =
          std::min(rows[edge], rows[(edge + gray.rows - 1) % gray.rows]);
      EXPECT_LT(edge_row, rows[centre] - 0.05) << "row grout " << k;
      if (cols[centre] > 0.5) {  // Not the lane line.
        const double edge_col =
            std::min(cols[edge], cols[(edge + gray.cols - 1) % gray.cols]);
        EXPECT_LT(edge_col, cols[centre] - 0.05) << "column grout " << k;
      }
    }
    // And nowhere else: no row between grout lines is as dark.
    for (int y = 0; y < gray.rows; ++y) {
      const double phase = std::fmod((y + 0.5) / tile_px, 1.0);
      const double from_edge = std::min(phase, 1.0 - phase) * tile_px;
      if (from_edge > 3.0) {
        EXPECT_GT(rows[y], rows[0] + 0.02) << "row " << y;
      }
    }
  }
}

// --- Natural floors and the surface ------------------------------------------

struct Stats {
  double brightness;  // Mean grey level.
  double contrast;    // Standard deviation of the grey level.
  double colour_var;  // Standard deviation of per-pixel saturation.
  double fine;        // Standard deviation of the Laplacian (fine texture).
};

Stats StatsOf(const cv::Mat& bgr) {
  const cv::Mat gray = Gray(bgr);
  cv::Scalar mean;
  cv::Scalar dev;
  cv::meanStdDev(gray, mean, dev);
  std::vector<cv::Mat> ch;
  cv::split(bgr, ch);
  const cv::Mat sat = cv::max(cv::max(ch[0], ch[1]), ch[2]) -
                      cv::min(cv::min(ch[0], ch[1]), ch[2]);
  cv::Scalar sat_mean;
  cv::Scalar sat_dev;
  cv::meanStdDev(sat, sat_mean, sat_dev);
  cv::Mat lap;
  cv::Laplacian(gray, lap, CV_32F);
  cv::Scalar lap_mean;
  cv::Scalar lap_dev;
  cv::meanStdDev(lap, lap_mean, lap_dev);
  return {mean[0], dev[0], sat_dev[0], lap_dev[0]};
}

TEST(NaturalFloors, SandRockAndCoralAreClearlyDifferent) {
  for (uint64_t seed : {1u, 9u}) {
    const Stats sand = StatsOf(Sand(seed).colour);
    const Stats rock = StatsOf(Rock(seed).colour);
    const Stats coral = StatsOf(Coral(seed).colour);
    // Sand is pale, rock darker.
    EXPECT_GT(sand.brightness, 0.55);
    EXPECT_LT(rock.brightness, 0.4);
    EXPECT_GT(sand.brightness, rock.brightness + 0.2);
    // Sand is finely grained, rock smoother at the pixel scale.
    EXPECT_GT(sand.fine, 1.5 * rock.fine);
    // Coral: clumps of varied colours make it far more contrasted and
    // varied in colour than either.
    EXPECT_GT(coral.contrast, 2.0 * sand.contrast);
    EXPECT_GT(coral.contrast, 2.0 * rock.contrast);
    EXPECT_GT(coral.colour_var, 2.0 * sand.colour_var);
    EXPECT_GT(coral.colour_var, 2.0 * rock.colour_var);
  }
}

TEST(NaturalFloors, SandIsPaleBeigeGrey) {
  const cv::Scalar m = cv::mean(Sand(4).colour);
  EXPECT_GT(m[2], m[0]);  // More red than blue: beige, not the water's cyan.
  EXPECT_LT(m[2] - m[0], 0.2);  // ... but only a little: greyish.
  EXPECT_GT(m[1], 0.55);
}

TEST(SurfaceFromBelow, BrightHighlightsOnADarkerBase) {
  const Texture t = SurfaceFromBelow(3);
  cv::Mat gray = Gray(t.colour).reshape(1, 1).clone();
  cv::sort(gray, gray, cv::SORT_ASCENDING);
  const float median = gray.at<float>(0, gray.cols / 2);
  const float p99 = gray.at<float>(0, gray.cols * 99 / 100);
  const float p1 = gray.at<float>(0, gray.cols / 100);
  EXPECT_LT(median, 0.6f);
  EXPECT_GT(p99, 0.85f);
  EXPECT_LT(p1, 0.3f);  // And dark wavy lines.
  // The highlights are white-cyan: blue at least as strong as red.
  cv::Mat bright;
  cv::compare(Gray(t.colour), 0.85, bright, cv::CMP_GT);
  const cv::Scalar hi = cv::mean(t.colour, bright);
  EXPECT_GE(hi[0], hi[2]);
}

// --- Caustics --------------------------------------------------------------

TEST(Caustics, IsAFloatMultiplierOfTheRequestedSize) {
  Caustics c(1);
  const cv::Mat& m = c.At(0.0);
  EXPECT_EQ(m.type(), CV_32FC1);
  EXPECT_EQ(m.rows, 256);
  EXPECT_EQ(m.cols, 256);
  EXPECT_FLOAT_EQ(c.metres_per_pixel(), 0.01f);
  EXPECT_TRUE(cv::checkRange(m, true, nullptr, 0.0, 10.0));

  Caustics odd(1, 100, 0.02f);  // Not a multiple of 8.
  EXPECT_EQ(odd.At(1.5).rows, 100);
  EXPECT_EQ(odd.At(1.5).cols, 100);
  EXPECT_FLOAT_EQ(odd.metres_per_pixel(), 0.02f);
}

TEST(Caustics, MeanNearOneWithBrightRidgesAndDarkGaps) {
  for (uint64_t seed : {1u, 5u}) {
    for (int size : {256, 100}) {
      Caustics c(seed, size);
      for (double t : {0.0, 0.7, 5.0, 123.4, 1e4}) {
        const cv::Mat& m = c.At(t);
        double lo = 0.0;
        double hi = 0.0;
        cv::minMaxLoc(m, &lo, &hi);
        const double mean = cv::mean(m)[0];
        EXPECT_GE(mean, 0.85) << seed << " " << size << " " << t;
        EXPECT_LE(mean, 1.15) << seed << " " << size << " " << t;
        EXPECT_GT(hi, 1.5) << seed << " " << size << " " << t;
        EXPECT_LT(hi, 3.0) << seed << " " << size << " " << t;
        EXPECT_LT(lo, 0.8) << seed << " " << size << " " << t;
        EXPECT_GT(lo, 0.4) << seed << " " << size << " " << t;
      }
    }
  }
}

TEST(Caustics, SameSeedAndTimeGiveTheSamePattern) {
  Caustics a(9);
  Caustics b(9);
  const cv::Mat first = a.At(3.25).clone();
  a.At(10.0);  // Another time in between must not matter.
  EXPECT_TRUE(SameBytes(first, a.At(3.25)));
  EXPECT_TRUE(SameBytes(first, b.At(3.25)));
}

TEST(Caustics, DifferentSeedsGiveDifferentPatterns) {
  Caustics a(1);
  Caustics b(2);
  EXPECT_GT(MeanAbsDiff(a.At(1.0).clone(), b.At(1.0)), 0.1);
}

TEST(Caustics, ChangesSmoothlyWithTime) {
  Caustics c(4);
  const cv::Mat t0 = c.At(2.0).clone();
  const cv::Mat next_frame = c.At(2.0 + 1.0 / 30.0).clone();
  const cv::Mat later = c.At(4.0).clone();
  const double frame_change = MeanAbsDiff(t0, next_frame);
  const double long_change = MeanAbsDiff(t0, later);
  EXPECT_GT(frame_change, 0.0);
  EXPECT_GT(long_change, 0.1);
  EXPECT_LT(frame_change, 0.5 * long_change);
}

TEST(Caustics, IsTileable) {
  Caustics c(6);
  for (double t : {0.0, 1.3, 77.7}) {
    EXPECT_TRUE(IsTileable(c.At(t))) << t;
  }
  Caustics odd(6, 100, 0.02f);
  EXPECT_TRUE(IsTileable(odd.At(2.0)));
}

TEST(Caustics, RidgesArePoolLikeDistancesApart) {
  // Count up-crossings of a bright level along every row: the typical
  // distance between ridges should be ~0.3-0.6 m.
  for (float mpp : {0.01f, 0.005f}) {
    Caustics c(2, 256, mpp);
    const cv::Mat& m = c.At(1.0);
    int crossings = 0;
    for (int y = 0; y < m.rows; ++y) {
      const float* row = m.ptr<float>(y);
      for (int x = 0; x < m.cols; ++x) {
        if (row[x] > 1.5f && row[(x + 1) % m.cols] <= 1.5f) ++crossings;
      }
    }
    const double metres = m.rows * m.cols * mpp;
    const double spacing = metres / crossings;
    EXPECT_GT(spacing, 0.2) << mpp;
    EXPECT_LT(spacing, 0.8) << mpp;
  }
}

// --- Tileable noise --------------------------------------------------------

TEST(TileableNoise, IsInUnitRangeAndUsesAllOfIt) {
  const cv::Mat n = TileableNoise(1, 128, 32, 4);
  ASSERT_EQ(n.type(), CV_32FC1);
  ASSERT_EQ(n.rows, 128);
  ASSERT_EQ(n.cols, 128);
  double lo = 0.0;
  double hi = 0.0;
  cv::minMaxLoc(n, &lo, &hi);
  EXPECT_GE(lo, 0.0);
  EXPECT_LE(hi, 1.0);
  EXPECT_LT(lo, 0.01);
  EXPECT_GT(hi, 0.99);
}

TEST(TileableNoise, IsPeriodic) {
  for (const auto& [size, period, octaves] :
       {std::tuple{256, 64, 5}, {128, 128, 1}, {100, 25, 3}, {96, 40, 2}}) {
    EXPECT_TRUE(IsTileable(TileableNoise(3, size, period, octaves)))
        << size << " " << period << " " << octaves;
  }
}

TEST(TileableNoise, DeterministicFromSeed) {
  EXPECT_TRUE(
      SameBytes(TileableNoise(5, 64, 16, 3), TileableNoise(5, 64, 16, 3)));
  EXPECT_GT(
      MeanAbsDiff(TileableNoise(5, 64, 16, 3), TileableNoise(6, 64, 16, 3)),
      0.05);
}

TEST(TileableNoise, BasePeriodSetsTheFeatureSize) {
  // Coarser base period, smoother noise: smaller neighbour differences.
  const Seam coarse = ColumnSeam(TileableNoise(2, 256, 128, 1));
  const Seam fine = ColumnSeam(TileableNoise(2, 256, 8, 1));
  EXPECT_LT(coarse.inside * 4.0, fine.inside);
}

TEST(TileableNoise, DegenerateArguments) {
  EXPECT_TRUE(TileableNoise(1, 0, 8, 3).empty());
  const cv::Mat n = TileableNoise(1, 32, 0, 0);  // Clamped, not a crash.
  EXPECT_EQ(n.rows, 32);
  EXPECT_TRUE(cv::checkRange(n, true, nullptr, 0.0, 1.0 + 1e-6));
}

}  // namespace
}  // namespace diverlink::sim
