// SPDX-License-Identifier: Apache-2.0
//
// Accuracy of a box diver detector (an ONNX model through
// perception/onnx_detector.h) in the paper's Table CNN_DF_com layout:
// positive / missed / wrong detections at IoU >= 0.5 (kBoxRule of
// eval/mdpm_metrics.h), mean IoU, and the detector's time per frame, on the
// sim's data-set episodes of a split (per water preset, diver-free scenes
// for false alarms) and on the real pool-diver frames.
//
// Frames are rendered in memory, JPEG-encoded and decoded again as a
// robot's camera stream reaches the server. Stateless functions; each call
// builds its own detector and renderer.

#ifndef DIVERLINK_EVAL_DIVER_EVAL_H_
#define DIVERLINK_EVAL_DIVER_EVAL_H_

#include <cstdio>
#include <string>

#include "absl/status/status.h"
#include "sim/dataset.h"

namespace diverlink::eval {

struct DiverEvalOptions {
  std::string model;  // A detector_model.proto description.
  sim::Split split = sim::Split::kVal;
  // Episodes of each kind (swimmer, signer, empty) from the split's first
  // seed, and frames per episode.
  int episodes = 40;
  int frames = 10;
  // Also run the Kalman box tracker and count its boxes.
  bool tracker = false;
};

absl::Status RunDiverEval(const DiverEvalOptions& options, std::FILE* out);

// The real pool-diver frames in `dir` (labels.csv key frames, interpolated
// as eval/README.md says); prints "skipped" when `dir` is absent.
absl::Status RunRealDiverEval(const std::string& model, const std::string& dir,
                              std::FILE* out);

}  // namespace diverlink::eval

#endif  // DIVERLINK_EVAL_DIVER_EVAL_H_
