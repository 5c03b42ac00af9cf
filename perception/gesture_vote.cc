// SPDX-License-Identifier: Apache-2.0

#include "perception/gesture_vote.h"

#include <utility>

#include "absl/strings/str_cat.h"

namespace diverlink::perception {

absl::StatusOr<std::unique_ptr<GestureVote>> GestureVote::Create(
    int window_frames, std::unique_ptr<GestureRecognizer> hands) {
  if (window_frames < 1 || window_frames > kMaxWindowFrames) {
    return absl::InvalidArgumentError(
        absl::StrCat("gesture vote: window_frames must be 1-", kMaxWindowFrames,
                     ", not ", window_frames));
  }
  if (hands == nullptr) {
    return absl::InvalidArgumentError("gesture vote: no recognizer to wrap");
  }
  return std::unique_ptr<GestureVote>(
      new GestureVote(window_frames, std::move(hands)));
}

GestureVote::GestureVote(int window_frames,
                         std::unique_ptr<GestureRecognizer> hands)
    : window_frames_(window_frames), hands_(std::move(hands)) {
  for (SideHistory& side : sides_) side.frames.reserve(window_frames_);
}

absl::StatusOr<std::vector<HandDetection>> GestureVote::Recognize(
    const cv::Mat& bgr, absl::Time time) {
  auto hands = hands_->Recognize(bgr, time);
  if (!hands.ok()) return hands;
  if (last_time_ && time - *last_time_ > kMaxGap) ForgetVotes();
  last_time_ = time;
  for (HandSide side : {HandSide::kLeft, HandSide::kRight}) {
    const HandDetection* on_side = nullptr;
    for (const HandDetection& h : *hands) {
      if (h.side == side) on_side = &h;
    }
    Record(side, on_side);
  }
  for (HandDetection& h : *hands) Rename(h);
  return hands;
}

void GestureVote::Reset() {
  ForgetVotes();
  last_time_.reset();
  hands_->Reset();
}

void GestureVote::ForgetVotes() {
  for (SideHistory& side : sides_) {
    side.frames.clear();
    side.next = 0;
  }
}

void GestureVote::Record(HandSide side, const HandDetection* hand) {
  SideHistory& history = sides_[static_cast<size_t>(side)];
  Seen seen;
  if (hand != nullptr) seen = {hand->gesture, hand->confidence};
  if (history.frames.size() < static_cast<size_t>(window_frames_)) {
    history.frames.push_back(seen);
  } else {
    history.frames[history.next] = seen;
  }
  history.next = (history.next + 1) % static_cast<size_t>(window_frames_);
}

void GestureVote::Rename(HandDetection& hand) const {
  const SideHistory& history = sides_[static_cast<size_t>(hand.side)];
  std::array<float, fsm::kGestureCount> votes{};
  for (const Seen& s : history.frames) {
    if (s.gesture) votes[static_cast<size_t>(*s.gesture)] += s.confidence;
  }
  // Starting from the newest frame's gesture gives it the ties.
  size_t winner = static_cast<size_t>(hand.gesture);
  for (size_t g = 0; g < votes.size(); ++g) {
    if (votes[g] > votes[winner]) winner = g;
  }
  hand.gesture = static_cast<fsm::Gesture>(winner);
  hand.confidence = votes[winner] / static_cast<float>(history.frames.size());
}

}  // namespace diverlink::perception
