// SPDX-License-Identifier: Apache-2.0
//
// The analysis gate: no more passes than slots at once, waiting callers
// admitted in the order they came, and a freed slot reused by the next
// caller without waiting.

#include "server/analysis_gate.h"

#include <atomic>
#include <memory>
#include <thread>
#include <vector>

#include "absl/time/clock.h"
#include "common/mutex.h"
#include "gtest/gtest.h"

namespace diverlink::server {
namespace {

// Until `gate` has `n` callers waiting.
void AwaitWaiting(AnalysisGate& gate, int n) {
  while (gate.Waiting() != n) absl::SleepFor(absl::Milliseconds(1));
}

TEST(AnalysisGateTest, NoMorePassesThanSlots) {
  AnalysisGate gate(2);
  auto first = std::make_unique<AnalysisGate::Pass>(gate.Enter());
  AnalysisGate::Pass second = gate.Enter();
  std::atomic<bool> third_in{false};
  std::thread third([&] {
    AnalysisGate::Pass pass = gate.Enter();
    third_in.store(true);
  });
  AwaitWaiting(gate, 1);
  EXPECT_FALSE(third_in.load());
  first.reset();
  third.join();
  EXPECT_TRUE(third_in.load());
  EXPECT_EQ(gate.Waiting(), 0);
}

TEST(AnalysisGateTest, WaitingCallersAreAdmittedInTheOrderTheyCame) {
  AnalysisGate gate(1);
  auto held = std::make_unique<AnalysisGate::Pass>(gate.Enter());
  Mutex mu;
  std::vector<int> admitted;
  std::vector<std::thread> callers;
  for (int id = 0; id < 5; ++id) {
    callers.emplace_back([&, id] {
      AnalysisGate::Pass pass = gate.Enter();
      MutexLock lock(&mu);
      admitted.push_back(id);
    });
    AwaitWaiting(gate, id + 1);  // Queued before the next one comes.
  }
  held.reset();
  for (std::thread& t : callers) t.join();
  MutexLock lock(&mu);
  EXPECT_EQ(admitted, (std::vector<int>{0, 1, 2, 3, 4}));
}

TEST(AnalysisGateTest, AFreedSlotIsReusedAndBadSlotCountsMeanOne) {
  AnalysisGate gate(0);
  for (int i = 0; i < 3; ++i) {
    AnalysisGate::Pass pass = gate.Enter();  // Would block if not returned.
  }
  EXPECT_EQ(gate.Waiting(), 0);
}

}  // namespace
}  // namespace diverlink::server
