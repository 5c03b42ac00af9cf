// SPDX-License-Identifier: Apache-2.0
//
// Camera frames the benchmarks share, rendered by the sim once per process.

#ifndef DIVERLINK_BENCH_FRAMES_H_
#define DIVERLINK_BENCH_FRAMES_H_

#include <cstdint>
#include <vector>

namespace diverlink::bench {

// A 640x480 pool frame with a diver 3 m ahead, JPEG quality 90, as the
// robot's camera sends it.
const std::vector<uint8_t>& PoolDiverJpeg();

}  // namespace diverlink::bench

#endif  // DIVERLINK_BENCH_FRAMES_H_
