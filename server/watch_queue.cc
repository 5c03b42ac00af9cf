// SPDX-License-Identifier: Apache-2.0

#include "server/watch_queue.h"

#include <algorithm>
#include <vector>

#include "common/proto_time.h"
#include "opencv2/imgcodecs.hpp"
#include "opencv2/imgproc.hpp"

namespace diverlink::server {

cv::Mat WatchQueue::PreviewOf(const cv::Mat& image,
                              const v1::FrameResult& result) {
  if (!preview_ || image.empty()) return cv::Mat();
  const absl::Time capture_time = FromProto(result.capture_time());
  // A clock that steps back starts the interval again rather than stopping
  // previews until it catches up.
  if (capture_time >= last_preview_ &&
      capture_time - last_preview_ < preview_->min_interval) {
    return cv::Mat();
  }
  last_preview_ = capture_time;
  const double scale =
      std::min(1.0, static_cast<double>(preview_->max_side) /
                        static_cast<double>(std::max(image.cols, image.rows)));
  cv::Mat preview;
  if (scale < 1.0) {
    cv::resize(image, preview,
               cv::Size(std::max(1, cvRound(image.cols * scale)),
                        std::max(1, cvRound(image.rows * scale))),
               0, 0, cv::INTER_AREA);
  } else {
    preview = image.clone();
  }
  return preview;
}

void WatchQueue::Push(const v1::FrameResult& result, const cv::Mat& image) {
  MutexLock lock(&mu_);
  if (closed_) return;
  if (static_cast<int>(queue_.size()) >= capacity_) {
    queue_.pop_front();
    ++dropped_;
  }
  queue_.push_back(Entry{result, PreviewOf(image, result)});
}

void WatchQueue::Close() {
  MutexLock lock(&mu_);
  closed_ = true;
}

WatchQueue::PopResult WatchQueue::Pop(absl::Duration timeout,
                                      v1::WatchSessionResponse& out) {
  Entry entry;
  {
    MutexLock lock(&mu_);
    auto ready = [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
      return !queue_.empty() || closed_;
    };
    mu_.AwaitWithTimeout(ready, timeout);
    if (queue_.empty())
      return closed_ ? PopResult::kClosed : PopResult::kTimeout;
    entry = std::move(queue_.front());
    queue_.pop_front();
    out.Clear();
    out.set_dropped_results(dropped_);
    dropped_ = 0;
  }
  *out.mutable_result() = std::move(entry.result);
  if (!entry.preview.empty()) {
    // Encoded outside the lock, so the session's Push never waits on it.
    std::vector<uchar> jpeg;
    if (cv::imencode(".jpg", entry.preview, jpeg,
                     {cv::IMWRITE_JPEG_QUALITY, preview_->jpeg_quality})) {
      out.set_preview_jpeg(jpeg.data(), jpeg.size());
    }
  }
  return PopResult::kResult;
}

}  // namespace diverlink::server
