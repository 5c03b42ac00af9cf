// SPDX-License-Identifier: Apache-2.0
//
// The session registry under concurrent opens: sessions are built outside
// its lock, so opens race between the check and the insert. However they
// interleave, one id makes one session and the caps hold.

#include "server/session_registry.h"

#include <atomic>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "fsm/builtin_grammars.h"
#include "gtest/gtest.h"

namespace diverlink::server {
namespace {

SessionDefaults Defaults() {
  SessionDefaults d;
  auto grammar = fsm::LoadBuiltinGrammar("default");
  EXPECT_TRUE(grammar.ok()) << grammar.status();
  if (grammar.ok()) d.grammars["default"] = *std::move(grammar);
  return d;
}

v1::OpenSession OpenOf(const std::string& id) {
  v1::OpenSession open;
  open.set_session_id(id);
  open.mutable_pipelines()->set_diver_detector(v1::DIVER_DETECTOR_NONE);
  open.mutable_pipelines()->set_gesture_recognizer(v1::GESTURE_RECOGNIZER_NONE);
  return open;
}

// Each of `threads` threads opens what `open_for(i)` names, all at once;
// returns each one's status code, and whether it resumed.
struct Outcome {
  absl::StatusCode code;
  bool resumed;
};
template <typename OpenFor>
std::vector<Outcome> OpenAtOnce(SessionRegistry& registry, int threads,
                                const std::string& owner, OpenFor open_for) {
  std::vector<Outcome> outcomes(threads);
  std::atomic<int> ready{0};
  std::vector<std::thread> pool;
  for (int i = 0; i < threads; ++i) {
    pool.emplace_back([&, i] {
      const v1::OpenSession open = open_for(i);
      ++ready;
      while (ready.load() < threads) std::this_thread::yield();
      auto attached = registry.Open(
          open, owner, [](const Session*) { return absl::OkStatus(); }, [] {},
          absl::Now());
      outcomes[i] = {attached.status().code(),
                     attached.ok() && attached->resumed};
    });
  }
  for (std::thread& t : pool) t.join();
  return outcomes;
}

TEST(SessionRegistryTest, ConcurrentOpensOfOneNewIdMakeOneSession) {
  for (int round = 0; round < 20; ++round) {
    SessionRegistry registry(Defaults(), 64, 8, absl::Seconds(60));
    const std::vector<Outcome> outcomes =
        OpenAtOnce(registry, 6, "", [](int) { return OpenOf("aqua-1"); });
    int opened = 0;
    for (const Outcome& o : outcomes) {
      if (o.code == absl::StatusCode::kOk) {
        ++opened;
        EXPECT_FALSE(o.resumed) << "round " << round;
      } else {
        // The others find it attached, as an open a moment later would.
        EXPECT_EQ(o.code, absl::StatusCode::kAlreadyExists)
            << "round " << round;
      }
    }
    EXPECT_EQ(opened, 1) << "round " << round;
    EXPECT_EQ(registry.size(), 1u) << "round " << round;
  }
}

TEST(SessionRegistryTest, ConcurrentOpensKeepTheCaps) {
  for (int round = 0; round < 20; ++round) {
    // At most 3 sessions in all.
    SessionRegistry everyone(Defaults(), 3, 8, absl::Seconds(60));
    std::vector<Outcome> outcomes = OpenAtOnce(
        everyone, 6, "", [](int i) { return OpenOf(absl::StrCat("s-", i)); });
    int opened = 0;
    for (const Outcome& o : outcomes) {
      opened += o.code == absl::StatusCode::kOk;
      if (o.code != absl::StatusCode::kOk) {
        EXPECT_EQ(o.code, absl::StatusCode::kResourceExhausted);
      }
    }
    EXPECT_EQ(opened, 3) << "round " << round;
    EXPECT_EQ(everyone.size(), 3u) << "round " << round;

    // At most 2 for one identity.
    SessionRegistry per_owner(Defaults(), 64, 2, absl::Seconds(60));
    outcomes = OpenAtOnce(per_owner, 6, "robot-a",
                          [](int i) { return OpenOf(absl::StrCat("s-", i)); });
    opened = 0;
    for (const Outcome& o : outcomes) opened += o.code == absl::StatusCode::kOk;
    EXPECT_EQ(opened, 2) << "round " << round;
    EXPECT_EQ(per_owner.size(), 2u) << "round " << round;
  }
}

}  // namespace
}  // namespace diverlink::server
