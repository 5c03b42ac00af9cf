// SPDX-License-Identifier: Apache-2.0
//
// The stream's input queue: image frames beyond capacity drop the oldest
// waiting one and count it; token-only frames are never dropped, the
// pusher waits for room instead; abandoning unblocks a waiting pusher and
// counts what was never handed out.

#include "server/frame_queue.h"

#include <atomic>
#include <thread>

#include "absl/time/clock.h"
#include "gtest/gtest.h"

namespace diverlink::server {
namespace {

Arrival Frame(uint64_t sequence, bool image) {
  Arrival a;
  a.request.mutable_frame()->set_sequence(sequence);
  if (image) a.request.mutable_frame()->mutable_image()->set_data("jpeg");
  a.received = absl::Now();
  return a;
}

TEST(FrameQueueTest, ImageFramesBeyondCapacityDropTheOldestAndCountIt) {
  FrameQueue queue(2);
  for (uint64_t s = 1; s <= 5; ++s) queue.Push(Frame(s, true));
  queue.Close();
  Arrival out;
  uint32_t dropped = 0;
  ASSERT_TRUE(queue.Pop(out, dropped));
  EXPECT_EQ(out.request.frame().sequence(), 4u);
  EXPECT_EQ(dropped, 3u);
  ASSERT_TRUE(queue.Pop(out, dropped));
  EXPECT_EQ(out.request.frame().sequence(), 5u);
  EXPECT_EQ(dropped, 0u);
  EXPECT_FALSE(queue.Pop(out, dropped));
}

TEST(FrameQueueTest, ATokenFrameIsKeptAndAnImageBehindItDroppedFirst) {
  FrameQueue queue(2);
  queue.Push(Frame(1, false));
  queue.Push(Frame(2, true));
  queue.Push(Frame(3, true));  // Drops 2, not the token frame 1.
  queue.Close();
  Arrival out;
  uint32_t dropped = 0;
  ASSERT_TRUE(queue.Pop(out, dropped));
  EXPECT_EQ(out.request.frame().sequence(), 1u);
  EXPECT_EQ(dropped, 1u);
  ASSERT_TRUE(queue.Pop(out, dropped));
  EXPECT_EQ(out.request.frame().sequence(), 3u);
}

TEST(FrameQueueTest, TokenFramesWaitForRoomAndAbandonReleasesThem) {
  FrameQueue queue(1);
  queue.Push(Frame(1, false));
  std::atomic<bool> pushed{false};
  std::thread pusher([&] {
    queue.Push(Frame(2, false));
    pushed = true;
  });
  absl::SleepFor(absl::Milliseconds(50));
  EXPECT_FALSE(pushed.load()) << "a token frame was dropped or overfilled";
  Arrival out;
  uint32_t dropped = 0;
  ASSERT_TRUE(queue.Pop(out, dropped));
  EXPECT_EQ(out.request.frame().sequence(), 1u);
  pusher.join();
  EXPECT_TRUE(pushed.load());
  ASSERT_TRUE(queue.Pop(out, dropped));
  EXPECT_EQ(out.request.frame().sequence(), 2u);
  EXPECT_EQ(dropped, 0u);

  // Nobody pops any more: a full queue must not hold the reader forever,
  // and what it kept is counted, not lost.
  queue.Push(Frame(3, false));
  std::atomic<bool> kept{true};
  std::thread blocked([&] { kept = queue.Push(Frame(4, false)); });
  absl::SleepFor(absl::Milliseconds(20));
  // Frame 3; frame 4 was never queued.
  EXPECT_EQ(queue.Abandon().frames, 1u);
  blocked.join();
  EXPECT_FALSE(kept.load());
  EXPECT_FALSE(queue.Push(Frame(5, true)));
}

// A stream that ends with frames waiting, some already dropped for newer
// ones, reports all of them: no result will.
TEST(FrameQueueTest, AbandonCountsWaitingAndUnreportedDrops) {
  FrameQueue queue(2);
  for (uint64_t s = 1; s <= 5; ++s) ASSERT_TRUE(queue.Push(Frame(s, true)));
  FrameQueue::Unanswered lost = queue.Abandon();
  EXPECT_EQ(lost.frames, 5u);  // 4 and 5 waiting, 1-3 dropped.
  EXPECT_EQ(lost.other_messages, 0u);
  lost = queue.Abandon();
  EXPECT_EQ(lost.frames + lost.other_messages, 0u);
}

// A message that is not a frame (a second `open`) is no frame of the
// session's, but it came off the wire all the same.
TEST(FrameQueueTest, AbandonCountsOtherMessagesApart) {
  FrameQueue queue(2);
  ASSERT_TRUE(queue.Push(Frame(1, true)));
  Arrival open;
  open.request.mutable_open()->set_session_id("again");
  ASSERT_TRUE(queue.Push(std::move(open)));
  const FrameQueue::Unanswered lost = queue.Abandon();
  EXPECT_EQ(lost.frames, 1u);
  EXPECT_EQ(lost.other_messages, 1u);
}

}  // namespace
}  // namespace diverlink::server
