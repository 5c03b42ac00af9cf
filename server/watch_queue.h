// SPDX-License-Identifier: Apache-2.0
//
// The bounded queue between a session and one watcher. The session pushes
// without ever blocking: when the watcher has fallen `capacity` results
// behind, the oldest is dropped and counted, so a slow console never slows
// the robot's stream. A watcher that asked for previews also gets, at most
// once per `min_interval` of capture time, a downscaled copy of the frame;
// the session only resizes it, and the JPEG is encoded on the watcher's own
// thread. Thread-safe.

#ifndef DIVERLINK_SERVER_WATCH_QUEUE_H_
#define DIVERLINK_SERVER_WATCH_QUEUE_H_

#include <cstdint>
#include <deque>
#include <optional>

#include "absl/time/time.h"
#include "common/mutex.h"
#include "diverlink/v1/diverlink.pb.h"
#include "opencv2/core.hpp"

namespace diverlink::server {

// What a watcher asked for, checked against the server's limits.
struct PreviewSettings {
  int max_side = 320;
  absl::Duration min_interval = absl::Milliseconds(500);
  int jpeg_quality = 70;
};

class WatchQueue {
 public:
  explicit WatchQueue(int capacity,
                      std::optional<PreviewSettings> preview = std::nullopt)
      : capacity_(capacity < 1 ? 1 : capacity), preview_(preview) {}

  WatchQueue(const WatchQueue&) = delete;
  WatchQueue& operator=(const WatchQueue&) = delete;

  // Never blocks. `image` is the decoded frame of `result` (empty when it
  // had none). Ignored once closed.
  void Push(const v1::FrameResult& result, const cv::Mat& image);

  // Ends the watch: Pop drains what is queued, then reports closed.
  void Close();

  enum class PopResult { kResult, kTimeout, kClosed };
  // Waits up to `timeout` for a result; on kResult fills `out` (result, its
  // preview when one was due, and the number dropped since the previous
  // Pop).
  PopResult Pop(absl::Duration timeout, v1::WatchSessionResponse& out);

 private:
  struct Entry {
    v1::FrameResult result;
    cv::Mat preview;  // Empty: none due.
  };

  // A downscaled copy of `image` when a preview is due for `result`.
  cv::Mat PreviewOf(const cv::Mat& image, const v1::FrameResult& result)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  const int capacity_;
  const std::optional<PreviewSettings> preview_;
  Mutex mu_;
  std::deque<Entry> queue_ ABSL_GUARDED_BY(mu_);
  uint32_t dropped_ ABSL_GUARDED_BY(mu_) = 0;
  bool closed_ ABSL_GUARDED_BY(mu_) = false;
  absl::Time last_preview_ ABSL_GUARDED_BY(mu_) = absl::InfinitePast();
};

}  // namespace diverlink::server

#endif  // DIVERLINK_SERVER_WATCH_QUEUE_H_
