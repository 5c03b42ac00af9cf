// SPDX-License-Identifier: Apache-2.0

#include "bench/frames.h"

#include "opencv2/imgcodecs.hpp"
#include "sim/renderer.h"
#include "sim/simulation.h"

namespace diverlink::bench {

sim::Scenario PoolSwimmer(int frames) {
  sim::Scenario s;
  s.set_preset("pool");
  s.set_seed(17);
  s.set_frames(frames);
  s.mutable_camera()->mutable_position()->set_z(-1.8f);
  sim::Swimmer* sw = s.add_swimmer();
  sw->mutable_start()->set_y(3.0f);
  sw->mutable_start()->set_z(-1.5f);
  return s;
}

std::vector<uint8_t> RenderJpeg(const sim::Scenario& scenario, int frame) {
  auto simulation = sim::Simulation::Create(scenario);
  sim::Renderer renderer(simulation->intrinsics(), simulation->environment());
  std::vector<uint8_t> jpeg;
  cv::imencode(".jpg", renderer.Render(simulation->At(frame), frame, nullptr),
               jpeg, {cv::IMWRITE_JPEG_QUALITY, 90});
  return jpeg;
}

const std::vector<uint8_t>& PoolDiverJpeg() {
  static const auto* jpeg =
      new std::vector<uint8_t>(RenderJpeg(PoolSwimmer(1), 0));
  return *jpeg;
}

}  // namespace diverlink::bench
