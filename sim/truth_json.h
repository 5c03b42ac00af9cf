// SPDX-License-Identifier: Apache-2.0
//
// Ground truth as JSON lines: one object per frame (schema in docs/sim.md).

#ifndef DIVERLINK_SIM_TRUTH_JSON_H_
#define DIVERLINK_SIM_TRUTH_JSON_H_

#include <string>

#include "sim/renderer.h"

namespace diverlink::sim {

// One line (no newline) for frame `frame` at `time_s` saved as `image`.
// `token` is the gesture pair the scene's signer holds, if any.
std::string TruthJsonLine(int frame, double time_s, const std::string& image,
                          const FrameTruth& truth);

}  // namespace diverlink::sim

#endif  // DIVERLINK_SIM_TRUTH_JSON_H_
