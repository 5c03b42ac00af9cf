// SPDX-License-Identifier: Apache-2.0
//
// Accuracy of a hand-gesture recognizer (perception/gesture_recognizer.h),
// counted as shared/spec/metrics.md says:
//   - per-hand gesture accuracy (class and side both right) per class, with
//     the confusion matrix, on the sim's signer episodes of a split (frames
//     where a token is held; transition frames are not labelled gestures);
//   - instruction accuracy on synthetic instruction videos: a signer scripted
//     with each instruction of a fixed list across the default grammar,
//     streamed through the recognizer and the session decoder; a video is
//     correct when the decoder emits exactly that instruction and nothing
//     else ("k / n instructions (g / m gestures)");
//   - the real frames: the `hover` sequence through the decoder at hold 2,
//     and the `stills` per hand.
// Frames are rendered in memory, JPEG-encoded and decoded again as a
// robot's stream reaches the server.

#ifndef DIVERLINK_EVAL_GESTURE_EVAL_H_
#define DIVERLINK_EVAL_GESTURE_EVAL_H_

#include <cstdio>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "perception/gesture_recognizer.h"
#include "sim/dataset.h"

namespace diverlink::eval {

// Builds a fresh recognizer (one per video).
using RecognizerFactory = std::function<
    absl::StatusOr<std::unique_ptr<perception::GestureRecognizer>>()>;

struct GestureEvalOptions {
  sim::Split split = sim::Split::kVal;
  int episodes = 40;     // Signer episodes for the per-hand accuracy.
  int frames = 60;       // Frames per episode.
  int hold_frames = 10;  // The decoder's hold (the paper's N) for the videos.
  // Sets of instruction videos: each set signs every EvalInstructions()
  // once, set k with the signers (diver, water, camera) of episodes
  // kInstructionFirstEpisode + k x kInstructionSetStride + i.
  int video_sets = 1;
};

// Instruction videos start at this episode of the split, away from the data
// set's signer episodes; each further set of videos 1000 episodes on.
inline constexpr uint64_t kInstructionFirstEpisode = 60'000;
inline constexpr uint64_t kInstructionSetStride = 1'000;
inline constexpr int kMaxVideoSets = 10;

// The instructions of the synthetic instruction videos, in the sim's words
// (sim::InstructionTokens): the six of gestures.md and more, across the
// default grammar.
const std::vector<std::string>& EvalInstructions();

absl::Status RunGestureEval(const GestureEvalOptions& options,
                            const RecognizerFactory& make, std::FILE* out);

// The real `hover` and `stills` folders under `real_dir`; prints "skipped"
// for a folder that is absent.
absl::Status RunRealGestureEval(const std::string& real_dir,
                                const RecognizerFactory& make, std::FILE* out);

}  // namespace diverlink::eval

#endif  // DIVERLINK_EVAL_GESTURE_EVAL_H_
