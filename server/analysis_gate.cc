// SPDX-License-Identifier: Apache-2.0

#include "server/analysis_gate.h"

namespace diverlink::server {

AnalysisGate::Pass AnalysisGate::Enter() {
  std::unique_lock<std::mutex> lock(mu_);
  if (free_ > 0 && queue_.empty()) {
    --free_;
    return Pass(this);
  }
  Waiter self;
  queue_.push_back(&self);
  self.admitted_cv.wait(lock, [&self] { return self.admitted; });
  return Pass(this);
}

int AnalysisGate::Waiting() {
  std::lock_guard<std::mutex> lock(mu_);
  return static_cast<int>(queue_.size());
}

void AnalysisGate::Leave() {
  std::lock_guard<std::mutex> lock(mu_);
  if (queue_.empty()) {
    ++free_;
    return;
  }
  // The slot passes straight to the oldest waiter, so a thread arriving
  // now cannot take it first. Notified under the lock: the waiter cannot
  // see `admitted` and return, destroying its Waiter, before this is done.
  Waiter* next = queue_.front();
  queue_.pop_front();
  next->admitted = true;
  next->admitted_cv.notify_one();
}

}  // namespace diverlink::server
