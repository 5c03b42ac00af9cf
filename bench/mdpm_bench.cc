// SPDX-License-Identifier: Apache-2.0
//
// MDPM tracker speed on one core at 640x480 with p = 10 (the issue's
// target: >= 1000 frames/s), on rendered frames of a swimming diver, for
// the intensity feature, for a flipper colour range and for the relative
// intensity evidence chosen on val (eval::ChosenRule, so that the bench
// times what docs/mdpm.md reports).

#include <vector>

#include "bench/frames.h"
#include "benchmark/benchmark.h"
#include "eval/mdpm_eval.h"
#include "perception/mdpm.h"
#include "sim/renderer.h"
#include "sim/simulation.h"

namespace diverlink {
namespace {

std::vector<cv::Mat> SwimmerFrames(int count) {
  sim::Scenario s = bench::PoolSwimmer(count);
  s.set_fps(10);
  s.mutable_swimmer(0)->set_kick_hz(1.5f);
  auto simulation = sim::Simulation::Create(s);
  sim::Renderer renderer(simulation->intrinsics(), simulation->environment());
  std::vector<cv::Mat> frames;
  for (int f = 0; f < count; ++f)
    frames.push_back(renderer.Render(simulation->At(f), f, nullptr));
  return frames;
}

void BM_MdpmProcess(benchmark::State& state) {
  static const std::vector<cv::Mat> frames = SwimmerFrames(60);
  perception::MdpmParams params;
  params.pool_size = 10;
  if (state.range(0) == 1) {
    params.colour = *perception::FlipperColourPreset("black");
  } else if (state.range(0) == 2) {
    params = eval::ParamsFor(eval::ChosenRule(), "");
  } else {
    // Dark windows: the black fins against the bright pool floor.
    params.range_high = 100;
  }
  perception::MdpmTracker tracker(params);
  int64_t frame = 0, detections = 0;
  for (auto _ : state) {
    auto d = tracker.Process(frames[frame % frames.size()],
                             absl::FromUnixMillis(frame * 100));
    detections += d.has_value();
    ++frame;
  }
  state.SetItemsProcessed(state.iterations());
  state.counters["detections"] = static_cast<double>(detections);
  state.SetLabel(state.range(0) == 1   ? "640x480, p=10, colour range"
                 : state.range(0) == 2 ? "640x480, p=10, chosen on val"
                                       : "640x480, p=10, intensity");
}
BENCHMARK(BM_MdpmProcess)
    ->Arg(0)
    ->Arg(1)
    ->Arg(2)
    ->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace diverlink

BENCHMARK_MAIN();
