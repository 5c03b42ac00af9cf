// SPDX-License-Identifier: Apache-2.0
//
// Diver detector speed on one core (the target for the shipped
// default: >= 200 frames/s, 640x480 JPEG decode included): the built-in
// compact model, and the paper's architecture when its export is given by
// DIVERLINK_PAPER_MODEL=path/to/model.textproto (380 MB: not shipped).

#include <cstdlib>
#include <memory>
#include <string>
#include <vector>

#include "benchmark/benchmark.h"
#include "opencv2/core/utility.hpp"
#include "opencv2/imgcodecs.hpp"
#include "perception/builtin_models.h"
#include "perception/onnx_detector.h"
#include "sim/renderer.h"
#include "sim/simulation.h"

namespace diverlink {
namespace {

// A 640x480 pool frame with a diver, as the robot's camera sends it.
const std::vector<uchar>& Jpeg() {
  static const std::vector<uchar>* jpeg = [] {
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
    auto* out = new std::vector<uchar>;
    cv::imencode(".jpg", renderer.Render(simulation->At(0), 0, nullptr), *out,
                 {cv::IMWRITE_JPEG_QUALITY, 90});
    return out;
  }();
  return *jpeg;
}

std::unique_ptr<perception::OnnxDetector> Detector(
    const absl::StatusOr<
        std::shared_ptr<const perception::LoadedDetectorModel>>& model,
    benchmark::State& state) {
  if (!model.ok()) {
    state.SkipWithError(std::string(model.status().message()).c_str());
    return nullptr;
  }
  auto detector = perception::OnnxDetector::Create(*model);
  if (!detector.ok()) {
    state.SkipWithError(std::string(detector.status().message()).c_str());
    return nullptr;
  }
  return *std::move(detector);
}

void Run(benchmark::State& state, perception::OnnxDetector& detector,
         bool decode) {
  const cv::Mat decoded = cv::imdecode(Jpeg(), cv::IMREAD_COLOR);
  int64_t found = 0;
  for (auto _ : state) {
    const cv::Mat image =
        decode ? cv::imdecode(Jpeg(), cv::IMREAD_COLOR) : decoded;
    auto detections = detector.Detect(image, absl::Now());
    found += detections.ok() && !detections->empty();
  }
  state.counters["frames/s"] = benchmark::Counter(
      static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.counters["with_detection"] =
      static_cast<double>(found) / static_cast<double>(state.iterations());
}

void BM_CompactDecodeAndDetect(benchmark::State& state) {
  cv::setNumThreads(1);
  auto detector = Detector(
      perception::LoadBuiltinDetectorModel(perception::kDefaultDiverModel),
      state);
  if (detector) Run(state, *detector, /*decode=*/true);
}
BENCHMARK(BM_CompactDecodeAndDetect)->Unit(benchmark::kMillisecond);

void BM_CompactDetectOnly(benchmark::State& state) {
  cv::setNumThreads(1);
  auto detector = Detector(
      perception::LoadBuiltinDetectorModel(perception::kDefaultDiverModel),
      state);
  if (detector) Run(state, *detector, /*decode=*/false);
}
BENCHMARK(BM_CompactDetectOnly)->Unit(benchmark::kMillisecond);

void BM_JpegDecodeOnly(benchmark::State& state) {
  cv::setNumThreads(1);
  for (auto _ : state) {
    benchmark::DoNotOptimize(cv::imdecode(Jpeg(), cv::IMREAD_COLOR));
  }
}
BENCHMARK(BM_JpegDecodeOnly)->Unit(benchmark::kMillisecond);

void BM_PaperDecodeAndDetect(benchmark::State& state) {
  cv::setNumThreads(1);
  const char* path = std::getenv("DIVERLINK_PAPER_MODEL");
  if (path == nullptr) {
    state.SkipWithError(
        "set DIVERLINK_PAPER_MODEL to the paper model's "
        "description");
    return;
  }
  auto detector = Detector(perception::LoadDetectorModel(path), state);
  if (detector) Run(state, *detector, /*decode=*/true);
}
BENCHMARK(BM_PaperDecodeAndDetect)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace diverlink

BENCHMARK_MAIN();
