// SPDX-License-Identifier: Apache-2.0
//
// Renderer speed on one core: a swimming-diver scene at 640x480 (the issue's
// target: >= 200 frames/s), with the background cached (fixed camera) and
// with a moving camera (ray-cast every frame). JPEG re-encoding is off so
// the figure is the renderer's own.

#include "benchmark/benchmark.h"
#include "sim/renderer.h"
#include "sim/simulation.h"

namespace diverlink::sim {
namespace {

Scenario SwimmerScene() {
  Scenario s;
  s.set_preset("pool");
  s.set_seed(5);
  s.set_frames(1000);
  s.set_fps(15);
  s.mutable_camera()->mutable_position()->set_z(-1.8f);
  s.mutable_camera()->set_pitch_deg(10);
  Swimmer* sw = s.add_swimmer();
  sw->mutable_start()->set_y(3);
  sw->mutable_start()->set_z(-1.2f);
  sw->set_kick_hz(1.5f);
  return s;
}

void BM_RenderSwimmer(benchmark::State& state) {
  const bool moving_camera = state.range(0) != 0;
  auto sim = Simulation::Create(SwimmerScene());
  if (!sim.ok()) {
    state.SkipWithError("scenario");
    return;
  }
  Environment env = sim->environment();
  env.jpeg_quality = 0;
  Renderer renderer(sim->intrinsics(), env);
  FrameTruth truth;
  int frame = 0;
  for (auto _ : state) {
    WorldState w = sim->At(frame % sim->frames());
    if (moving_camera)
      w.camera.position.x() += 0.001f * static_cast<float>(frame);
    cv::Mat image = renderer.Render(w, frame, &truth);
    benchmark::DoNotOptimize(image.data);
    ++frame;
  }
  state.SetItemsProcessed(state.iterations());
  state.SetLabel(moving_camera ? "640x480, camera moving"
                               : "640x480, camera fixed");
}
BENCHMARK(BM_RenderSwimmer)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace diverlink::sim

BENCHMARK_MAIN();
