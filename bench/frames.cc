// SPDX-License-Identifier: Apache-2.0

#include "bench/frames.h"

#include "opencv2/imgcodecs.hpp"
#include "sim/renderer.h"
#include "sim/simulation.h"

namespace diverlink::bench {

const std::vector<uint8_t>& PoolDiverJpeg() {
  static const std::vector<uint8_t>* jpeg = [] {
    sim::Scenario s;
    s.set_preset("pool");
    s.set_seed(17);
    s.set_frames(1);
    s.mutable_camera()->mutable_position()->set_z(-1.8f);
    sim::Swimmer* sw = s.add_swimmer();
    sw->mutable_start()->set_y(3.0f);
    sw->mutable_start()->set_z(-1.5f);
    auto simulation = sim::Simulation::Create(s);
    sim::Renderer renderer(simulation->intrinsics(), simulation->environment());
    auto* out = new std::vector<uint8_t>;
    cv::imencode(".jpg", renderer.Render(simulation->At(0), 0, nullptr), *out,
                 {cv::IMWRITE_JPEG_QUALITY, 90});
    return out;
  }();
  return *jpeg;
}

}  // namespace diverlink::bench
