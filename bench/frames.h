// SPDX-License-Identifier: Apache-2.0
//
// Camera frames the benchmarks share, rendered by the sim.

#ifndef DIVERLINK_BENCH_FRAMES_H_
#define DIVERLINK_BENCH_FRAMES_H_

#include <cstdint>
#include <vector>

#include "sim/scenario.pb.h"

namespace diverlink::bench {

// The pool scene the benchmarks time: a diver swimming away 3 m ahead of a
// camera 1.8 m deep, seed 17, `frames` long; the rest at its defaults.
sim::Scenario PoolSwimmer(int frames);

// Frame `frame` of `scenario`, rendered and JPEG-encoded at quality 90, as
// the robot's camera sends it.
std::vector<uint8_t> RenderJpeg(const sim::Scenario& scenario, int frame);

// The first frame of PoolSwimmer, as RenderJpeg gives it, rendered once per
// process.
const std::vector<uint8_t>& PoolDiverJpeg();

}  // namespace diverlink::bench

#endif  // DIVERLINK_BENCH_FRAMES_H_
