// SPDX-License-Identifier: Apache-2.0

#include "server/frame_queue.h"

#include <algorithm>
#include <utility>

namespace diverlink::server {
namespace {

bool Droppable(const Arrival& a) {
  return a.request.has_frame() && a.request.frame().has_image();
}

}  // namespace

bool FrameQueue::Push(Arrival arrival) {
  MutexLock lock(&mu_);
  auto room = [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    return closed_ || abandoned_ ||
           static_cast<int>(waiting_.size()) < capacity_ ||
           std::any_of(waiting_.begin(), waiting_.end(), Droppable);
  };
  mu_.Await(room);
  if (closed_ || abandoned_) return false;
  if (static_cast<int>(waiting_.size()) >= capacity_) {
    waiting_.erase(std::find_if(waiting_.begin(), waiting_.end(), Droppable));
    ++dropped_;
  }
  waiting_.push_back(std::move(arrival));
  return true;
}

void FrameQueue::Close() {
  MutexLock lock(&mu_);
  closed_ = true;
}

FrameQueue::Unanswered FrameQueue::Abandon() {
  MutexLock lock(&mu_);
  abandoned_ = true;
  Unanswered lost;
  lost.frames = dropped_;
  for (const Arrival& a : waiting_) {
    ++(a.request.has_frame() ? lost.frames : lost.other_messages);
  }
  waiting_.clear();
  dropped_ = 0;
  return lost;
}

bool FrameQueue::Pop(Arrival& out, uint32_t& dropped) {
  MutexLock lock(&mu_);
  auto ready = [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    return !waiting_.empty() || closed_;
  };
  mu_.Await(ready);
  if (waiting_.empty()) return false;
  out = std::move(waiting_.front());
  waiting_.pop_front();
  dropped = dropped_;
  dropped_ = 0;
  return true;
}

}  // namespace diverlink::server
