// SPDX-License-Identifier: Apache-2.0
//
// Between a stream's reader and the session's processing: at most
// `capacity` requests wait. When one more arrives, the oldest waiting frame
// that carries an image is dropped and counted (latest frame wins): a robot
// whose camera outruns the server gets results for fresh frames instead of
// a growing backlog. Frames without an image (a client's own tokens) cost
// almost nothing to process and each is an observation the decoder needs,
// so they are never dropped: the reader waits for room instead, and the
// transport's flow control slows the client. Memory stays bounded whatever
// the client sends. Thread-safe: one thread pushes, another pops.

#ifndef DIVERLINK_SERVER_FRAME_QUEUE_H_
#define DIVERLINK_SERVER_FRAME_QUEUE_H_

#include <cstdint>
#include <deque>

#include "absl/time/time.h"
#include "common/mutex.h"
#include "diverlink/v1/diverlink.pb.h"

namespace diverlink::server {

// A request as the stream's reader got it.
struct Arrival {
  v1::StreamSessionRequest request;
  absl::Time received;
};

class FrameQueue {
 public:
  explicit FrameQueue(int capacity) : capacity_(capacity < 1 ? 1 : capacity) {}

  FrameQueue(const FrameQueue&) = delete;
  FrameQueue& operator=(const FrameQueue&) = delete;

  // Queues `arrival`, dropping the oldest waiting image frame when full;
  // waits for room when nothing waiting may be dropped. Once closed or
  // abandoned, keeps nothing and returns false.
  bool Push(Arrival arrival);

  // No more requests will come: Pop drains what waits, then returns false.
  void Close();
  // What Abandon discarded that no result will report: frames waiting or
  // dropped since the last Pop, and other messages waiting.
  struct Unanswered {
    uint32_t frames = 0;
    uint32_t other_messages = 0;
  };
  // Nobody pops any more: Push returns at once and keeps nothing.
  Unanswered Abandon();

  // Waits for the oldest waiting request. False once closed and empty.
  // `dropped` is the number dropped since the previous Pop.
  bool Pop(Arrival& out, uint32_t& dropped);

 private:
  const int capacity_;
  Mutex mu_;
  std::deque<Arrival> waiting_ ABSL_GUARDED_BY(mu_);
  uint32_t dropped_ ABSL_GUARDED_BY(mu_) = 0;
  bool closed_ ABSL_GUARDED_BY(mu_) = false;
  bool abandoned_ ABSL_GUARDED_BY(mu_) = false;
};

}  // namespace diverlink::server

#endif  // DIVERLINK_SERVER_FRAME_QUEUE_H_
