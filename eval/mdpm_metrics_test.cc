// SPDX-License-Identifier: Apache-2.0
//
// The counting behind diverlink-eval mdpm: IoU, MDPM's "IoU >= 0.2 or
// centre inside" rule, positive / missed / wrong / false-alarm counts on
// hand-made frames, the real labels' key-frame interpolation; and the
// scenes' seeds, so that val and test never share one.

#include "eval/mdpm_metrics.h"

#include <cmath>
#include <cstdio>
#include <optional>

#include "eval/mdpm_eval.h"
#include "gtest/gtest.h"

namespace diverlink::eval {
namespace {

TEST(IouTest, IdenticalDisjointAndPartial) {
  const cv::Rect a(0, 0, 10, 10);
  EXPECT_DOUBLE_EQ(Iou(a, a), 1.0);
  EXPECT_DOUBLE_EQ(Iou(a, cv::Rect(10, 0, 10, 10)), 0.0);  // Touching.
  EXPECT_DOUBLE_EQ(Iou(a, cv::Rect(50, 50, 5, 5)), 0.0);
  // Half of each: 50 / (100 + 100 - 50).
  EXPECT_DOUBLE_EQ(Iou(a, cv::Rect(5, 0, 10, 10)), 50.0 / 150.0);
  // One inside the other: 25 / 100.
  EXPECT_DOUBLE_EQ(Iou(a, cv::Rect(2, 2, 5, 5)), 0.25);
  EXPECT_DOUBLE_EQ(Iou(cv::Rect(2, 2, 5, 5), a), 0.25);
}

TEST(IouTest, EmptyBoxesGiveZero) {
  EXPECT_DOUBLE_EQ(Iou(cv::Rect(), cv::Rect()), 0.0);
  EXPECT_DOUBLE_EQ(Iou(cv::Rect(0, 0, 10, 10), cv::Rect(2, 2, 0, 5)), 0.0);
}

TEST(CentreInsideTest, HalfOpenLabel) {
  const cv::Rect label(100, 100, 50, 40);  // [100, 150) x [100, 140).
  EXPECT_TRUE(CentreInside(cv::Rect(110, 110, 10, 10), label));
  // Centre (100, 105): on the left edge, inside.
  EXPECT_TRUE(CentreInside(cv::Rect(90, 100, 20, 10), label));
  // Centre (150, 120): on the exclusive right edge, outside.
  EXPECT_FALSE(CentreInside(cv::Rect(140, 110, 20, 20), label));
  // Centre (125, 99.5): just above.
  EXPECT_FALSE(CentreInside(cv::Rect(120, 90, 10, 19), label));
  EXPECT_FALSE(CentreInside(cv::Rect(), label));
  EXPECT_FALSE(CentreInside(cv::Rect(110, 110, 10, 10), cv::Rect()));
}

TEST(MdpmMatchesTest, CentreInsideWithSmallIouIsPositive) {
  // A 30 px window on the fins of a big diver box: IoU ~0.02.
  const cv::Rect label(100, 100, 200, 300);
  const cv::Rect fins(180, 350, 30, 30);
  ASSERT_LT(Iou(fins, label), 0.2);
  EXPECT_TRUE(MdpmMatches(fins, label));
}

TEST(MdpmMatchesTest, IouAtLeastPointTwoWithCentreOutsideIsPositive) {
  // label [0, 100) x [0, 100); box [60, 160) x [0, 100): IoU 40 / 160 =
  // 0.25, centre (110, 50) outside.
  const cv::Rect label(0, 0, 100, 100);
  const cv::Rect box(60, 0, 100, 100);
  ASSERT_FALSE(CentreInside(box, label));
  ASSERT_DOUBLE_EQ(Iou(box, label), 0.25);
  EXPECT_TRUE(MdpmMatches(box, label));
  // The threshold is inclusive: IoU exactly 0.2 (40 / 200) with the centre
  // outside.
  const cv::Rect wide(0, 0, 100, 100), shifted(60, 0, 140, 100);
  ASSERT_FALSE(CentreInside(shifted, wide));
  ASSERT_DOUBLE_EQ(Iou(shifted, wide), 0.2);
  EXPECT_TRUE(MdpmMatches(shifted, wide));
}

TEST(MdpmMatchesTest, NeitherRuleIsWrong) {
  const cv::Rect label(0, 0, 100, 100);
  // IoU 10 * 100 / (10000 + 10000 - 1000) ~ 0.053, centre (140, 50).
  const cv::Rect box(90, 0, 100, 100);
  ASSERT_LT(Iou(box, label), 0.2);
  ASSERT_FALSE(CentreInside(box, label));
  EXPECT_FALSE(MdpmMatches(box, label));
  EXPECT_FALSE(MdpmMatches(cv::Rect(300, 300, 30, 30), label));
}

TEST(BoxRuleTest, NeedsIouOfHalfAndIgnoresTheCentre) {
  const cv::Rect label(0, 0, 100, 100);
  // The MDPM rule's fin window (centre inside, IoU 0.09) is wrong for a box
  // detector; IoU 0.5 exactly (100 x 100 against 100 x 50 inside it) is
  // positive.
  EXPECT_EQ(Classify(cv::Rect(35, 35, 30, 30), label, kBoxRule),
            Outcome::kWrong);
  EXPECT_EQ(Classify(cv::Rect(35, 35, 30, 30), label), Outcome::kPositive);
  EXPECT_EQ(Classify(cv::Rect(0, 0, 100, 50), label, kBoxRule),
            Outcome::kPositive);
  EXPECT_EQ(Classify(cv::Rect(0, 0, 100, 49), label, kBoxRule),
            Outcome::kWrong);
}

TEST(ClassifyTest, AllFiveOutcomes) {
  const cv::Rect diver(100, 100, 100, 200);
  EXPECT_EQ(Classify(cv::Rect(130, 250, 30, 30), diver), Outcome::kPositive);
  EXPECT_EQ(Classify(std::nullopt, diver), Outcome::kMissed);
  EXPECT_EQ(Classify(cv::Rect(400, 10, 30, 30), diver), Outcome::kWrong);
  EXPECT_EQ(Classify(cv::Rect(400, 10, 30, 30), std::nullopt),
            Outcome::kFalseAlarm);
  EXPECT_EQ(Classify(std::nullopt, std::nullopt), Outcome::kTrueNegative);
  // An empty label is no diver; an empty detection is none.
  EXPECT_EQ(Classify(cv::Rect(1, 1, 5, 5), cv::Rect()), Outcome::kFalseAlarm);
  EXPECT_EQ(Classify(cv::Rect(), diver), Outcome::kMissed);
}

TEST(DetectionCountsTest, CountsPercentagesAndMeanIou) {
  const cv::Rect diver(0, 0, 100, 100);
  DetectionCounts c;
  // Positive, IoU 1.
  EXPECT_EQ(c.Add(diver, diver), Outcome::kPositive);
  // Positive by its centre, IoU 0.25.
  EXPECT_EQ(c.Add(cv::Rect(25, 25, 50, 50), diver), Outcome::kPositive);
  EXPECT_EQ(c.Add(std::nullopt, diver), Outcome::kMissed);
  // Wrong, IoU 0.
  EXPECT_EQ(c.Add(cv::Rect(300, 300, 30, 30), diver), Outcome::kWrong);
  // Diver-free frames: two false alarms in four.
  c.Add(cv::Rect(5, 5, 30, 30), std::nullopt);
  c.Add(cv::Rect(50, 5, 30, 30), std::nullopt);
  c.Add(std::nullopt, std::nullopt);
  c.Add(std::nullopt, std::nullopt);

  EXPECT_EQ(c.positive, 2);
  EXPECT_EQ(c.missed, 1);
  EXPECT_EQ(c.wrong, 1);
  EXPECT_EQ(c.labelled(), 4);
  EXPECT_EQ(c.diver_free, 4);
  EXPECT_EQ(c.false_alarms, 2);
  EXPECT_DOUBLE_EQ(c.positive_pct(), 50.0);
  EXPECT_DOUBLE_EQ(c.missed_pct(), 25.0);
  EXPECT_DOUBLE_EQ(c.wrong_pct(), 25.0);
  EXPECT_DOUBLE_EQ(c.positive_pct() + c.missed_pct() + c.wrong_pct(), 100.0);
  EXPECT_DOUBLE_EQ(c.false_alarm_pct(), 50.0);
  EXPECT_DOUBLE_EQ(c.mean_iou_positive(), (1.0 + 0.25) / 2);
  EXPECT_DOUBLE_EQ(c.mean_iou_all(), (1.0 + 0.25) / 4);
  // Apparent sizes 1 and 0.5 of the label's: geometric mean sqrt(0.5); the
  // wrong box, a tenth of the label's, is not in it.
  EXPECT_DOUBLE_EQ(c.size_ratio_positive(), std::sqrt(0.5));
}

TEST(DetectionCountsTest, EmptyCountsGiveZeroNotNan) {
  const DetectionCounts c;
  EXPECT_EQ(c.labelled(), 0);
  EXPECT_DOUBLE_EQ(c.positive_pct(), 0.0);
  EXPECT_DOUBLE_EQ(c.false_alarm_pct(), 0.0);
  EXPECT_DOUBLE_EQ(c.mean_iou_positive(), 0.0);
  EXPECT_DOUBLE_EQ(c.mean_iou_all(), 0.0);
  EXPECT_DOUBLE_EQ(c.size_ratio_positive(), 1.0);
}

TEST(DetectionCountsTest, SumsAdd) {
  const cv::Rect diver(0, 0, 10, 10);
  DetectionCounts a, b;
  a.Add(diver, diver);
  a.Add(std::nullopt, std::nullopt);
  b.Add(std::nullopt, diver);
  b.Add(diver, std::nullopt);
  // Positive by IoU 0.25, twice the size.
  b.Add(cv::Rect(0, 0, 20, 20), diver);
  a += b;
  EXPECT_EQ(a.positive, 2);
  EXPECT_EQ(a.missed, 1);
  EXPECT_EQ(a.wrong, 0);
  EXPECT_EQ(a.diver_free, 2);
  EXPECT_EQ(a.false_alarms, 1);
  EXPECT_DOUBLE_EQ(a.mean_iou_all(), (1.0 + 0.25) / 3);
  EXPECT_DOUBLE_EQ(a.size_ratio_positive(), std::sqrt(2.0));
}

TEST(KeyBoxesTest, ParsesAndInterpolatesLinearly) {
  auto keys = ParseKeyBoxes(
      "# comment, 990..1040\n"
      "frame,x0,y0,x1,y1\n"
      "1005,300,0,560,375\n"  // Out of order on purpose.
      "990,170,0,560,370\n");
  ASSERT_TRUE(keys.ok()) << keys.status();
  ASSERT_EQ(keys->size(), 2u);
  EXPECT_EQ((*keys)[0].frame, 990);
  EXPECT_EQ(InterpolateBox(*keys, 990), cv::Rect(170, 0, 390, 370));
  EXPECT_EQ(InterpolateBox(*keys, 1005), cv::Rect(300, 0, 260, 375));
  // 1000: two thirds of the way, x0 = 170 + 130 * 2 / 3 = 256.7 -> 257,
  // y1 = 370 + 5 * 2 / 3 = 373.3 -> 373.
  EXPECT_EQ(InterpolateBox(*keys, 1000),
            cv::Rect(cv::Point(257, 0), cv::Point(560, 373)));
  EXPECT_FALSE(InterpolateBox(*keys, 989).has_value());
  EXPECT_FALSE(InterpolateBox(*keys, 1006).has_value());
}

TEST(KeyBoxesTest, RejectsMalformedLines) {
  EXPECT_FALSE(ParseKeyBoxes("990,170,0,560\n").ok());
  EXPECT_FALSE(ParseKeyBoxes("990,170,0,100,370\n").ok());  // x1 < x0.
  EXPECT_FALSE(ParseKeyBoxes("abc,1,2,3,4\n").ok());
}

TEST(SwimmerScenarioTest, SeedsFinsAndFrameRatesFollowTheEpisode) {
  const uint64_t val = sim::SeedsOf(sim::Split::kVal).first;
  const uint64_t test = sim::SeedsOf(sim::Split::kTest).first;
  for (int c = 0; c < 4; ++c) {
    for (int e = 0; e < 8; ++e) {
      auto s = SwimmerScenario(sim::Split::kVal, c, e, 30);
      ASSERT_TRUE(s.ok()) << s.status();
      EXPECT_EQ(s->seed(), val + 1000 * c + e);
      ASSERT_EQ(s->swimmer_size(), 1);
      EXPECT_EQ(s->swimmer(0).fins(), kFinColours[e % 4]);
      EXPECT_FLOAT_EQ(s->fps(), e < 4 ? 10.0f : 15.0f);
      EXPECT_EQ(s->preset(), c < 2 ? "pool" : "reef");
      const float kick = s->swimmer(0).kick_hz();
      EXPECT_GE(kick, 1.0f);
      EXPECT_LE(kick, 2.0f);
      const float heading = s->swimmer(0).heading_deg();
      if (c % 2 == 0) {
        EXPECT_LE(std::abs(heading), 15.0f);
      } else {
        EXPECT_NEAR(std::abs(heading), 90.0f, 10.0f);
      }
      auto t = SwimmerScenario(sim::Split::kTest, c, e, 30);
      ASSERT_TRUE(t.ok());
      EXPECT_EQ(t->seed(), test + 1000 * c + e);
    }
  }
  EXPECT_FALSE(SwimmerScenario(sim::Split::kVal, 4, 0, 30).ok());
  EXPECT_FALSE(SwimmerScenario(sim::Split::kVal, 0, 1000, 30).ok());
}

TEST(NegativeScenarioTest, NoDiverAndSeedsAfterTheCases) {
  const uint64_t val = sim::SeedsOf(sim::Split::kVal).first;
  for (int k = 0; k < static_cast<int>(NegativeKinds().size()); ++k) {
    auto s = NegativeScenario(sim::Split::kVal, k, 3, 30);
    ASSERT_TRUE(s.ok()) << s.status();
    EXPECT_EQ(s->seed(), val + 1000 * (4 + k) + 3);
    EXPECT_EQ(s->swimmer_size(), 0);
    EXPECT_EQ(s->signer_size(), 0);
  }
}

TEST(RunSyntheticEvalTest, ComparingIsRefusedOnTest) {
  SyntheticEvalOptions o;
  o.split = sim::Split::kTest;
  o.compare = true;
  const absl::Status s = RunSyntheticEval(o, stdout);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
}

TEST(RunRealEvalTest, SkipsAnAbsentFolder) {
  std::FILE* out = std::tmpfile();
  ASSERT_NE(out, nullptr);
  EXPECT_TRUE(RunRealEval("/nonexistent/pool-diver", out).ok());
  std::rewind(out);
  char line[200] = {};
  ASSERT_NE(std::fgets(line, sizeof(line), out), nullptr);
  EXPECT_STREQ(line, "skipped: no real data at /nonexistent/pool-diver\n");
  std::fclose(out);
}

}  // namespace
}  // namespace diverlink::eval
