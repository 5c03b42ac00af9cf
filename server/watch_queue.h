// SPDX-License-Identifier: Apache-2.0
//
// The bounded queue between a session and one watcher. The session pushes
// without ever blocking: when the watcher has fallen `capacity` results
// behind, the oldest is dropped and counted, so a slow console never slows
// the robot's stream. Thread-safe.

#ifndef DIVERLINK_SERVER_WATCH_QUEUE_H_
#define DIVERLINK_SERVER_WATCH_QUEUE_H_

#include <cstdint>
#include <deque>

#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "diverlink/v1/diverlink.pb.h"

namespace diverlink::server {

class WatchQueue {
 public:
  explicit WatchQueue(int capacity) : capacity_(capacity < 1 ? 1 : capacity) {}

  WatchQueue(const WatchQueue&) = delete;
  WatchQueue& operator=(const WatchQueue&) = delete;

  // Never blocks. Ignored once closed.
  void Push(const v1::FrameResult& result);

  // Ends the watch: Pop drains what is queued, then reports closed.
  void Close();

  enum class PopResult { kResult, kTimeout, kClosed };
  // Waits up to `timeout` for a result; on kResult fills `out` (result and
  // the number dropped since the previous Pop).
  PopResult Pop(absl::Duration timeout, v1::WatchSessionResponse& out);

 private:
  const int capacity_;
  absl::Mutex mu_;
  std::deque<v1::FrameResult> queue_ ABSL_GUARDED_BY(mu_);
  uint32_t dropped_ ABSL_GUARDED_BY(mu_) = 0;
  bool closed_ ABSL_GUARDED_BY(mu_) = false;
};

}  // namespace diverlink::server

#endif  // DIVERLINK_SERVER_WATCH_QUEUE_H_
