// SPDX-License-Identifier: Apache-2.0
//
// common/mutex.h: a waiter wakes when another thread makes its condition
// true (without signalling), timeouts give up with the condition's value,
// and the lock excludes.

#include "common/mutex.h"

#include <thread>
#include <vector>

#include "absl/time/clock.h"
#include "gtest/gtest.h"

namespace diverlink {
namespace {

TEST(MutexTest, AwaitWakesWhenAnotherThreadMakesTheConditionTrue) {
  Mutex mu;
  int stage = 0;
  std::thread other([&] {
    for (int want = 1; want <= 3; want += 2) {
      MutexLock lock(&mu);
      mu.Await([&] { return stage == want; });
      ++stage;  // Hands back to the main thread.
    }
  });
  for (int want = 0; want <= 2; want += 2) {
    MutexLock lock(&mu);
    mu.Await([&] { return stage == want; });
    ++stage;
  }
  other.join();
  MutexLock lock(&mu);
  EXPECT_EQ(stage, 4);
}

TEST(MutexTest, AwaitWithTimeoutGivesUpAndReportsTheCondition) {
  Mutex mu;
  MutexLock lock(&mu);
  EXPECT_FALSE(
      mu.AwaitWithTimeout([] { return false; }, absl::Milliseconds(20)));
  EXPECT_TRUE(mu.AwaitWithTimeout([] { return true; }, absl::ZeroDuration()));
  EXPECT_FALSE(mu.AwaitWithTimeout([] { return false; }, -absl::Seconds(1)));
  EXPECT_FALSE(mu.AwaitWithDeadline([] { return false; },
                                    absl::Now() + absl::Milliseconds(20)));
  EXPECT_FALSE(
      mu.AwaitWithDeadline([] { return false; }, absl::InfinitePast()));
}

TEST(MutexTest, AwaitWithTimeoutReturnsTrueWhenWokenInTime) {
  Mutex mu;
  bool ready = false;
  std::thread setter([&] {
    absl::SleepFor(absl::Milliseconds(10));
    MutexLock lock(&mu);
    ready = true;
  });
  {
    MutexLock lock(&mu);
    EXPECT_TRUE(
        mu.AwaitWithTimeout([&] { return ready; }, absl::InfiniteDuration()));
  }
  setter.join();
}

TEST(MutexTest, ExcludesOtherHolders) {
  Mutex mu;
  long counter = 0;
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&] {
      for (int i = 0; i < 20000; ++i) {
        MutexLock lock(&mu);
        ++counter;
      }
    });
  }
  for (std::thread& t : threads) t.join();
  MutexLock lock(&mu);
  EXPECT_EQ(counter, 80000);
}

TEST(NotificationTest, WaitSeesANotifyFromAnotherThread) {
  Notification done;
  EXPECT_FALSE(done.WaitForNotificationWithTimeout(absl::Milliseconds(5)));
  std::thread notifier([&] { done.Notify(); });
  EXPECT_TRUE(done.WaitForNotificationWithTimeout(absl::InfiniteDuration()));
  notifier.join();
  EXPECT_TRUE(done.WaitForNotificationWithTimeout(absl::ZeroDuration()));
}

}  // namespace
}  // namespace diverlink
