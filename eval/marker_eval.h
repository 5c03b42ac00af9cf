// SPDX-License-Identifier: Apache-2.0
//
// Marker cards against hand gestures on the same scenes (issue 11,
// docs/markers.md): each episode is a sim signer rendered twice from one
// seed, holding the built-in deck's whole-token cards ("pair" mode) and
// signing with its hands, at fixed distances in each water preset. Per
// (preset, distance) it counts
//   - marker detection rate: frames whose shown, visible card (truth) has
//     its id among the detected markers / frames a visible card is shown;
//   - token accuracy: frames where the recognizer's token equals the held
//     token / frames a token is held, for the cards (MarkerGestureRecognizer)
//     and for the hands with the region pipeline and the end-to-end
//     detector (as ../shared/spec/metrics.md counts a whole token: both
//     hands' class and side right);
//   - false tokens: transition frames on which a recognizer still reports a
//     token / transition frames.
// Frames go through JPEG as a robot's stream does.

#ifndef DIVERLINK_EVAL_MARKER_EVAL_H_
#define DIVERLINK_EVAL_MARKER_EVAL_H_

#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "eval/gesture_eval.h"
#include "sim/dataset.h"

namespace diverlink::eval {

struct MarkerEvalOptions {
  sim::Split split = sim::Split::kTest;
  int episodes = 4;  // Per (preset, distance) cell.
  int frames = 40;   // Per episode.
  std::vector<std::string> presets = {"pool", "reef", "murky"};
  std::vector<float> distances_m = {1, 2, 3, 4, 6};
  std::string out_dir;  // Writes markers.csv there when set.
};

// The counts of one (preset, distance) cell.
struct MarkerCell {
  std::string preset;
  float distance_m = 0;
  int64_t card_frames = 0;      // A visible card shown (truth).
  int64_t cards_detected = 0;   // ... and its id detected.
  int64_t token_frames = 0;     // A token held.
  int64_t marker_tokens = 0;    // Right tokens: cards.
  int64_t region_tokens = 0;    // Hands, region pipeline.
  int64_t detector_tokens = 0;  // Hands, end-to-end detector.
  int64_t transition_frames = 0;
  int64_t marker_false = 0;  // Tokens reported on transition frames.
  int64_t region_false = 0;
  int64_t detector_false = 0;
};

// Runs every cell; `region` and `detector` build the two hand pipelines
// (fresh per episode). Prints the markdown table to `out`; fills `cells`
// when not null. Refuses the training split.
absl::Status RunMarkerEval(const MarkerEvalOptions& options,
                           const RecognizerFactory& region,
                           const RecognizerFactory& detector, std::FILE* out,
                           std::vector<MarkerCell>* cells = nullptr);

}  // namespace diverlink::eval

#endif  // DIVERLINK_EVAL_MARKER_EVAL_H_
