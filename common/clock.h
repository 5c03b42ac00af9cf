// SPDX-License-Identifier: Apache-2.0
//
// A clock for pacing and timeouts that reads as wall time but never steps:
// it takes the wall time once, when created, and from then on advances
// with the steady clock. NTP correcting the system clock, by a second or an
// hour, moves absl::Now() but not this clock, so a control loop paced by
// it neither stalls for the step's length nor bursts, and durations on it
// (a 50 s hover, a watchdog) last what they say.

#ifndef DIVERLINK_COMMON_CLOCK_H_
#define DIVERLINK_COMMON_CLOCK_H_

#include <chrono>

#include "absl/time/time.h"

namespace diverlink {

class MonotonicClock {
 public:
  // Reads `start` now.
  explicit MonotonicClock(absl::Time start);

  absl::Time Now() const;

 private:
  absl::Time start_;
  std::chrono::steady_clock::time_point steady_start_;
};

// The process's clock: wall time at its first call, steady since.
// Thread-safe.
absl::Time MonotonicNow();

}  // namespace diverlink

#endif  // DIVERLINK_COMMON_CLOCK_H_
