// SPDX-License-Identifier: Apache-2.0
#include "perception/area_resize.h"

#include <gtest/gtest.h>

#include <string>

#include "opencv2/imgproc.hpp"

namespace diverlink::perception {
namespace {

cv::Mat Noise(cv::Size size, int type, uint64_t seed) {
  cv::Mat image(size, type);
  cv::RNG rng(seed);
  rng.fill(image, cv::RNG::UNIFORM, 0, 256);
  return image;
}

// Pixels where `a` and `b` differ, after checking they differ by at most 1.
int Differences(const cv::Mat& a, const cv::Mat& b) {
  EXPECT_EQ(a.size(), b.size());
  EXPECT_EQ(a.type(), b.type());
  if (a.size() != b.size() || a.type() != b.type()) return -1;
  cv::Mat diff;
  cv::absdiff(a, b, diff);
  double worst = 0;
  cv::minMaxLoc(diff.reshape(1), nullptr, &worst);
  EXPECT_LE(worst, 1);
  return cv::countNonZero(diff.reshape(1));
}

struct Case {
  cv::Size from, to;
  int type;
};

class AreaResizeMatchesOpenCv : public testing::TestWithParam<Case> {};

TEST_P(AreaResizeMatchesOpenCv, ButForRoundingOnHalves) {
  const Case& c = GetParam();
  const cv::Mat src = Noise(c.from, c.type, 7);
  cv::Mat expected, got;
  cv::resize(src, expected, c.to, 0, 0, cv::INTER_AREA);
  AreaResizer resizer;
  resizer.Resize(src, c.to, got);
  // Uniform noise makes every weight matter: a wrong tap or row shows as
  // differences of many grey levels, not one. Exact halves are common (for
  // 480 -> 128 rows every value is a multiple of 1/60, and 1 in 60 is a
  // half), and float rounding may send those either way.
  const int differences = Differences(expected, got);
  EXPECT_LE(differences,
            static_cast<int>(expected.total()) * expected.channels() / 50)
      << c.from << " -> " << c.to;
}

INSTANTIATE_TEST_SUITE_P(
    Sizes, AreaResizeMatchesOpenCv,
    testing::Values(Case{{640, 480}, {160, 128}, CV_8UC3},  // The diver CNN.
                    Case{{640, 480}, {300, 200}, CV_8UC3},
                    Case{{97, 61}, {32, 32}, CV_8UC3},  // A hand's crop.
                    Case{{641, 479}, {160, 120}, CV_8UC1},
                    Case{{333, 250}, {100, 250}, CV_8UC4},  // One axis only.
                    Case{{64, 64}, {63, 1}, CV_8UC3}));

TEST(AreaResizeTest, ReadsARegionOfALargerImage) {
  const cv::Mat frame = Noise({640, 480}, CV_8UC3, 11);
  const cv::Mat crop = frame(cv::Rect(101, 57, 93, 71));
  cv::Mat expected, got;
  cv::resize(crop.clone(), expected, {32, 32}, 0, 0, cv::INTER_AREA);
  AreaResizer resizer;
  resizer.Resize(crop, {32, 32}, got);
  EXPECT_LE(Differences(expected, got), 10);
}

TEST(AreaResizeTest, ResizesAnImageIntoItself) {
  cv::Mat image = Noise({640, 480}, CV_8UC3, 5);
  cv::Mat expected;
  cv::resize(image, expected, {160, 128}, 0, 0, cv::INTER_AREA);
  AreaResizer resizer;
  resizer.Resize(image, {160, 128}, image);
  EXPECT_LE(Differences(expected, image), 2000);
}

TEST(AreaResizeTest, ReplansWhenTheSizesChange) {
  AreaResizer resizer;
  cv::Mat got, expected;
  for (const cv::Size from : {cv::Size(640, 480), cv::Size(97, 61),
                              cv::Size(640, 480), cv::Size(300, 301)}) {
    const cv::Mat src =
        Noise(from, CV_8UC3, static_cast<uint64_t>(from.area()));
    resizer.Resize(src, {32, 30}, got);
    cv::resize(src, expected, {32, 30}, 0, 0, cv::INTER_AREA);
    EXPECT_LE(Differences(expected, got), 10) << from;
  }
}

TEST(AreaResizeTest, IsOpenCvItselfWhereThatIsFastOrNotEightBit) {
  AreaResizer resizer;
  cv::Mat got, expected;
  // Whole-number factors, enlarging, and float images go to cv::resize.
  const cv::Mat frame = Noise({640, 480}, CV_8UC3, 3);
  for (const cv::Size to :
       {cv::Size(320, 240), cv::Size(800, 600), cv::Size(640, 480)}) {
    resizer.Resize(frame, to, got);
    cv::resize(frame, expected, to, 0, 0, cv::INTER_AREA);
    EXPECT_EQ(Differences(expected, got), 0) << to;
  }
  cv::Mat floats;
  frame.convertTo(floats, CV_32F, 1 / 255.0);
  resizer.Resize(floats, {160, 128}, got);
  cv::resize(floats, expected, {160, 128}, 0, 0, cv::INTER_AREA);
  ASSERT_EQ(got.type(), CV_32FC3);
  EXPECT_EQ(cv::norm(got, expected, cv::NORM_INF), 0);
}

}  // namespace
}  // namespace diverlink::perception
