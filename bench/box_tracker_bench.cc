// SPDX-License-Identifier: Apache-2.0
//
// Kalman box tracker speed on one core: one Update per frame with 1-3
// divers swimming smooth loops across a 640x480 image (with detector
// jitter), at 10 frames/s of capture time. The loops are periodic in the
// cycled frames, so tracks persist instead of restarting every cycle.

#include <cmath>
#include <random>
#include <vector>

#include "benchmark/benchmark.h"
#include "perception/box_tracker.h"

namespace diverlink {
namespace {

constexpr int kFrames = 300;

std::vector<std::vector<perception::Detection>> Frames(int divers) {
  std::mt19937 rng(7);
  std::normal_distribution<float> jitter(0, 2);
  std::vector<std::vector<perception::Detection>> frames(kFrames);
  for (int f = 0; f < kFrames; ++f) {
    const double phase = 2 * M_PI * f / kFrames;
    for (int d = 0; d < divers; ++d) {
      // Each diver on its own ellipse, a third of the image apart.
      const double a = phase + 2 * M_PI * d / 3;
      const float x = static_cast<float>(280 + 200 * std::cos(a));
      const float y = static_cast<float>(180 + 120 * std::sin(a));
      frames[f].push_back(
          perception::Detection{cv::Rect2f(x + jitter(rng), y + jitter(rng),
                                           80 + jitter(rng), 120 + jitter(rng)),
                                perception::ObjectClass::kDiver, 0.8f});
    }
  }
  return frames;
}

void BM_BoxTrackerUpdate(benchmark::State& state) {
  const std::vector<std::vector<perception::Detection>> frames =
      Frames(static_cast<int>(state.range(0)));
  perception::BoxTracker tracker{perception::BoxTrackerParams()};
  const cv::Size image(640, 480);
  int64_t frame = 0, tracks = 0;
  for (auto _ : state) {
    const std::vector<perception::Track> out = tracker.Update(
        frames[frame % kFrames], absl::FromUnixMillis(frame * 100), image);
    tracks += static_cast<int64_t>(out.size());
    benchmark::DoNotOptimize(out.data());
    ++frame;
  }
  state.SetItemsProcessed(state.iterations());
  // Confirmed tracks per frame: the divers' count when association holds.
  state.counters["tracks_per_frame"] =
      static_cast<double>(tracks) / static_cast<double>(frame);
}
BENCHMARK(BM_BoxTrackerUpdate)->DenseRange(1, 3)->Unit(benchmark::kNanosecond);

}  // namespace
}  // namespace diverlink

BENCHMARK_MAIN();
