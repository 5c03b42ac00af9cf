// SPDX-License-Identifier: Apache-2.0
//
// A built-in scripted session: a diver signing the paper's six test
// instructions (../shared/spec/gestures.md) as client tokens, with the
// transition frames a real diver produces between gestures (hands lost, a
// wrong gesture for a frame or two). The demo streams it; it needs no
// camera and no model.

#ifndef DIVERLINK_CLIENT_SCRIPTED_SESSION_H_
#define DIVERLINK_CLIENT_SCRIPTED_SESSION_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/time/time.h"
#include "diverlink/v1/diverlink.pb.h"

namespace diverlink::client {

struct ScriptedInstruction {
  std::string description;               // What the diver means.
  std::vector<v1::GestureToken> tokens;  // {left, right} pairs, in order.
  std::string expected_text;             // What the default grammar decodes.
};

// The six test instructions, in the order of gestures.md.
std::vector<ScriptedInstruction> SixTestInstructions();

struct ScriptOptions {
  int hold_frames = 10;  // The session's hold threshold.
  double fps = 10.0;     // Capture rate of the simulated camera.
  absl::Time start = absl::UnixEpoch();
  uint64_t first_sequence = 1;
};

// Frames for `instructions`: each token is held hold_frames + 2 frames, with
// 3 transition frames (no hands, a wrong gesture, no hands) before it.
std::vector<v1::Frame> ScriptFrames(
    const std::vector<ScriptedInstruction>& instructions,
    const ScriptOptions& options);

}  // namespace diverlink::client

#endif  // DIVERLINK_CLIENT_SCRIPTED_SESSION_H_
