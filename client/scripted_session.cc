// SPDX-License-Identifier: Apache-2.0

#include "client/scripted_session.h"

#include <cmath>

#include "google/protobuf/util/time_util.h"

namespace diverlink::client {
namespace {

v1::GestureToken Pair(v1::Gesture left, v1::Gesture right) {
  v1::GestureToken t;
  t.set_left(left);
  t.set_right(right);
  return t;
}

}  // namespace

std::vector<ScriptedInstruction> SixTestInstructions() {
  using namespace v1;  // The Gesture enum's values.
  const GestureToken stop = Pair(GESTURE_ZERO, GESTURE_ZERO);
  const GestureToken contd = Pair(GESTURE_PIC, GESTURE_ZERO);
  const GestureToken go = Pair(GESTURE_OK, GESTURE_OK);
  const GestureToken snap = Pair(GESTURE_PIC, GESTURE_PIC);
  const GestureToken exec = Pair(GESTURE_PIC, GESTURE_TWO);
  const GestureToken and_ = Pair(GESTURE_PIC, GESTURE_OK);
  return {
      {"STOP current program, HOVER for 50 s, GO",
       {stop, Pair(GESTURE_FIVE, GESTURE_FIVE), Pair(GESTURE_OK, GESTURE_FIVE),
        go},
       "STOP HOVER 50s GO"},
      {"CONTD current program, take SNAPSHOTS for 20 s, GO",
       {contd, snap, Pair(GESTURE_OK, GESTURE_TWO), go},
       "CONTD SNAP 20s GO"},
      {"CONTD current program, update parameter 3 to DECREASE, GO",
       {contd, Pair(GESTURE_THREE, GESTURE_PIC),
        Pair(GESTURE_LEFT, GESTURE_PIC), go},
       "CONTD PARAM 3 DECREASE GO"},
      {"STOP current program, EXECUTE program 1, GO",
       {stop, exec, Pair(GESTURE_OK, GESTURE_ONE), go},
       "STOP EXEC 1 GO"},
      {"Stop the current task and execute program 2 while taking snapshots",
       {stop, exec, Pair(GESTURE_OK, GESTURE_TWO), and_, snap, go},
       "STOP EXEC 2 AND SNAP GO"},
      {"Take pictures for 50 s and then start following the diver",
       {stop, snap, Pair(GESTURE_OK, GESTURE_FIVE), and_,
        Pair(GESTURE_FIVE, GESTURE_ONE), go},
       "STOP SNAP 50s AND FOLLOW GO"},
  };
}

std::vector<v1::Frame> ScriptFrames(
    const std::vector<ScriptedInstruction>& instructions,
    const ScriptOptions& options) {
  std::vector<v1::Frame> frames;
  uint64_t sequence = options.first_sequence;
  const absl::Duration period = absl::Seconds(1.0 / options.fps);
  auto add = [&](const v1::GestureToken* token) {
    v1::Frame& f = frames.emplace_back();
    f.set_sequence(sequence);
    const absl::Time t =
        options.start +
        period * static_cast<double>(sequence - options.first_sequence);
    *f.mutable_capture_time() =
        google::protobuf::util::TimeUtil::NanosecondsToTimestamp(
            absl::ToUnixNanos(t));
    if (token) *f.mutable_client_token() = *token;
    ++sequence;
  };
  // A transition frame: the hands move and are misread for a moment.
  const v1::GestureToken misread = Pair(v1::GESTURE_THREE, v1::GESTURE_FOUR);
  for (const ScriptedInstruction& instruction : instructions) {
    for (const v1::GestureToken& token : instruction.tokens) {
      add(nullptr);
      add(&misread);
      add(nullptr);
      for (int i = 0; i < options.hold_frames + 2; ++i) add(&token);
    }
  }
  return frames;
}

}  // namespace diverlink::client
