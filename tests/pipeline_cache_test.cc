// SPDX-License-Identifier: Apache-2.0
//
// The pipeline cache: pipelines come back under their own key only, reset,
// most recent first, and no more are kept than its capacity.

#include "server/pipeline_cache.h"

#include <memory>
#include <utility>
#include <vector>

#include "gtest/gtest.h"

namespace diverlink::server {
namespace {

// A detector that counts how often it was told to forget.
class ResetCounter : public perception::DiverDetector {
 public:
  absl::StatusOr<std::vector<perception::Detection>> Detect(
      const cv::Mat&, absl::Time) override {
    return std::vector<perception::Detection>{};
  }
  void Reset() override { ++resets; }
  bool needs_sequence() const override { return true; }
  int resets = 0;
};

// Pipelines holding a ResetCounter; `*out` points at it.
Pipelines WithCounter(ResetCounter** out) {
  auto detector = std::make_unique<ResetCounter>();
  *out = detector.get();
  Pipelines p;
  p.diver_detector = std::move(detector);
  return p;
}

TEST(PipelineCacheTest, GivesBackUnderTheSameKeyOnlyAndResetFirst) {
  PipelineCache cache(2);
  EXPECT_FALSE(cache.Take("cnn").has_value());
  ResetCounter* counter;
  cache.Give("cnn", WithCounter(&counter));
  EXPECT_EQ(counter->resets, 1) << "state of the last image must not survive";
  EXPECT_FALSE(cache.Take("mdpm").has_value());
  EXPECT_EQ(cache.idle(), 1u);
  std::optional<Pipelines> taken = cache.Take("cnn");
  ASSERT_TRUE(taken.has_value());
  EXPECT_EQ(taken->diver_detector.get(), counter);
  EXPECT_EQ(taken->gesture_recognizer, nullptr);
  EXPECT_EQ(cache.idle(), 0u);
  EXPECT_FALSE(cache.Take("cnn").has_value()) << "taken once only";
}

TEST(PipelineCacheTest, KeepsTheMostRecentUpToItsCapacity) {
  PipelineCache cache(2);
  ResetCounter *oldest, *middle, *newest;
  cache.Give("cnn", WithCounter(&oldest));
  cache.Give("cnn", WithCounter(&middle));
  cache.Give("other", WithCounter(&newest));
  EXPECT_EQ(cache.idle(), 2u);
  std::optional<Pipelines> a = cache.Take("cnn");
  ASSERT_TRUE(a.has_value());
  EXPECT_EQ(a->diver_detector.get(), middle);
  EXPECT_FALSE(cache.Take("cnn").has_value()) << "the oldest was dropped";
  std::optional<Pipelines> b = cache.Take("other");
  ASSERT_TRUE(b.has_value());
  EXPECT_EQ(b->diver_detector.get(), newest);
}

TEST(PipelineCacheTest, ZeroCapacityKeepsNothing) {
  PipelineCache cache(0);
  ResetCounter* counter;
  cache.Give("cnn", WithCounter(&counter));
  EXPECT_EQ(cache.idle(), 0u);
  EXPECT_FALSE(cache.Take("cnn").has_value());
}

}  // namespace
}  // namespace diverlink::server
