// SPDX-License-Identifier: Apache-2.0

#include "server/watch_queue.h"

namespace diverlink::server {

void WatchQueue::Push(const v1::FrameResult& result) {
  absl::MutexLock lock(&mu_);
  if (closed_) return;
  if (static_cast<int>(queue_.size()) >= capacity_) {
    queue_.pop_front();
    ++dropped_;
  }
  queue_.push_back(result);
}

void WatchQueue::Close() {
  absl::MutexLock lock(&mu_);
  closed_ = true;
}

WatchQueue::PopResult WatchQueue::Pop(absl::Duration timeout,
                                      v1::WatchSessionResponse& out) {
  absl::MutexLock lock(&mu_);
  auto ready = [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    return !queue_.empty() || closed_;
  };
  mu_.AwaitWithTimeout(absl::Condition(&ready), timeout);
  if (queue_.empty()) return closed_ ? PopResult::kClosed : PopResult::kTimeout;
  out.Clear();
  *out.mutable_result() = std::move(queue_.front());
  queue_.pop_front();
  out.set_dropped_results(dropped_);
  dropped_ = 0;
  return PopResult::kResult;
}

}  // namespace diverlink::server
