// SPDX-License-Identifier: Apache-2.0
//
// The pilot's per-frame and per-tick work on one core: encoding a 640x480
// camera frame as the JPEG it streams (quality 85, the default), the same
// from 1280x720 with the resize to 640x480, and one controller tick with a
// new result (the servo's four PIDs, the executor, watchdog and slew).

#include <vector>

#include "absl/time/time.h"
#include "benchmark/benchmark.h"
#include "client/pilot/config.h"
#include "client/pilot/controller.h"
#include "client/pilot/pilot.h"
#include "opencv2/core/utility.hpp"
#include "opencv2/imgproc.hpp"
#include "sim/renderer.h"
#include "sim/simulation.h"

namespace diverlink::pilot {
namespace {

// A rendered pool swimmer, as the camera would deliver it.
cv::Mat CameraFrame(int width, int height) {
  sim::Scenario s;
  s.set_preset("pool");
  s.set_seed(5);
  s.set_width(width);
  s.set_height(height);
  sim::Swimmer* sw = s.add_swimmer();
  sw->mutable_start()->set_y(2.5f);
  auto simulation = sim::Simulation::Create(s);
  sim::Renderer renderer(simulation->intrinsics(), simulation->environment());
  return renderer.Render(simulation->At(3), 3, nullptr);
}

void Encode(benchmark::State& state, int width, int height) {
  cv::setNumThreads(1);
  const cv::Mat image = CameraFrame(width, height);
  const PilotConfig config = DefaultPilotConfig();
  std::vector<unsigned char> scratch;
  v1::Frame frame;
  uint64_t sequence = 0;
  for (auto _ : state) {
    EncodeFrame(image, config.camera(), ++sequence, absl::UnixEpoch(), scratch,
                frame);
    benchmark::DoNotOptimize(frame.image().data().size());
  }
  state.counters["jpeg_bytes"] = static_cast<double>(scratch.size());
}

void BM_EncodeFrame640x480(benchmark::State& state) { Encode(state, 640, 480); }
BENCHMARK(BM_EncodeFrame640x480)->Unit(benchmark::kMillisecond);

void BM_EncodeFrame1280x720Resized(benchmark::State& state) {
  Encode(state, 1280, 720);
}
BENCHMARK(BM_EncodeFrame1280x720Resized)->Unit(benchmark::kMillisecond);

void BM_ControllerTickWithResult(benchmark::State& state) {
  auto controller = Controller::Create(DefaultPilotConfig(), nullptr);
  v1::FrameResult result;
  v1::DiverDetection* d = result.add_divers();
  d->set_confidence(0.9f);
  d->set_track_id(1);
  absl::Time t = absl::FromUnixSeconds(1000);
  for (auto _ : state) {
    t += absl::Milliseconds(50);
    const int64_t ns = absl::ToUnixNanos(t);
    result.mutable_capture_time()->set_seconds(ns / 1000000000);
    result.mutable_capture_time()->set_nanos(static_cast<int>(ns % 1000000000));
    const float x = 0.3f + 0.2f * static_cast<float>((ns / 50000000) % 7) / 7;
    d->mutable_normalized_box()->set_x_min(x);
    d->mutable_normalized_box()->set_x_max(x + 0.2f);
    d->mutable_normalized_box()->set_y_min(0.3f);
    d->mutable_normalized_box()->set_y_max(0.6f);
    (*controller)->OnResult(result, t);
    benchmark::DoNotOptimize((*controller)->Tick(t));
  }
}
BENCHMARK(BM_ControllerTickWithResult);

}  // namespace
}  // namespace diverlink::pilot

BENCHMARK_MAIN();
