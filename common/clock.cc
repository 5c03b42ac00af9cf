// SPDX-License-Identifier: Apache-2.0

#include "common/clock.h"

#include "absl/time/clock.h"

namespace diverlink {

MonotonicClock::MonotonicClock(absl::Time start)
    : start_(start), steady_start_(std::chrono::steady_clock::now()) {}

absl::Time MonotonicClock::Now() const {
  return start_ +
         absl::FromChrono(std::chrono::steady_clock::now() - steady_start_);
}

absl::Time MonotonicNow() {
  static const MonotonicClock* const clock = new MonotonicClock(absl::Now());
  return clock->Now();
}

}  // namespace diverlink
