// SPDX-License-Identifier: Apache-2.0
//
// The actors' geometry (divers with articulated bodies and kicking fins,
// robots, fish, flickering distractors) and their drawing into the
// renderer's frame, each part coloured by the water between it and the
// camera. Used by Renderer; pure functions, thread-safe.

#ifndef DIVERLINK_SIM_ACTORS_H_
#define DIVERLINK_SIM_ACTORS_H_

#include "opencv2/core.hpp"
#include "sim/camera.h"
#include "sim/renderer.h"
#include "sim/water.h"
#include "sim/world.h"

namespace diverlink::sim {

// Draws every actor of `world` far to near into `radiance` (CV_32FC3, after
// water) and `labels` (CV_8UC1, 0 where no actor is), then fills `truth`
// (when not null) from the labels. At most 254 actor parts per frame.
void DrawActors(const WorldState& world, const Intrinsics& k,
                const Water& water, cv::Mat& radiance, cv::Mat& labels,
                FrameTruth* truth);

}  // namespace diverlink::sim

#endif  // DIVERLINK_SIM_ACTORS_H_
