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

#include "bench/frames.h"
#include "benchmark/benchmark.h"
#include "opencv2/core/utility.hpp"
#include "opencv2/imgcodecs.hpp"
#include "perception/builtin_models.h"
#include "perception/onnx_detector.h"

namespace diverlink {
namespace {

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
  const cv::Mat decoded =
      cv::imdecode(bench::PoolDiverJpeg(), cv::IMREAD_COLOR);
  int64_t found = 0;
  for (auto _ : state) {
    const cv::Mat image =
        decode ? cv::imdecode(bench::PoolDiverJpeg(), cv::IMREAD_COLOR)
               : decoded;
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
    benchmark::DoNotOptimize(
        cv::imdecode(bench::PoolDiverJpeg(), cv::IMREAD_COLOR));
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
