// SPDX-License-Identifier: Apache-2.0
//
// The monotonic clock reads as the wall time it started from and runs at
// the steady clock's pace. (Stepping the system clock, which it exists
// for, needs root; the test can only show it does not read absl::Now().)

#include "common/clock.h"

#include "absl/time/clock.h"
#include "gtest/gtest.h"

namespace diverlink {
namespace {

TEST(MonotonicClockTest, StartsAtItsStartAndRunsOn) {
  // A start an hour off the wall time, as after NTP stepped the clock.
  const absl::Time start = absl::Now() - absl::Hours(1);
  MonotonicClock clock(start);
  const absl::Time first = clock.Now();
  EXPECT_GE(first, start);
  EXPECT_LT(first - start, absl::Seconds(5));
  absl::SleepFor(absl::Milliseconds(20));
  const absl::Time later = clock.Now();
  EXPECT_GE(later - first, absl::Milliseconds(20));
  // Still an hour behind the wall clock: it never reads absl::Now().
  EXPECT_GT(absl::Now() - later, absl::Minutes(59));
}

TEST(MonotonicClockTest, NeverGoesBack) {
  MonotonicClock clock(absl::UnixEpoch());
  absl::Time last = clock.Now();
  for (int i = 0; i < 100000; ++i) {
    const absl::Time now = clock.Now();
    ASSERT_GE(now, last) << "read " << i;
    last = now;
  }
}

TEST(MonotonicClockTest, TheProcessClockReadsAsWallTime) {
  const absl::Time wall = absl::Now();
  const absl::Time now = MonotonicNow();
  EXPECT_LT(absl::AbsDuration(now - wall), absl::Seconds(5));
  EXPECT_GE(MonotonicNow(), now);
}

}  // namespace
}  // namespace diverlink
