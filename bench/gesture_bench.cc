// SPDX-License-Identifier: Apache-2.0
//
// Gesture pipeline speed on one core (the targets at 640x480, JPEG
// decode included: pipeline A, region selection + the 32x32 CNN, >= 200
// frames/s; pipeline B, the end-to-end detector, >= 60): a 640x480 pool
// frame of a diver signing, decoded and recognised per iteration; also the
// detector with the CNN re-reading its hands (the server's default) and
// region selection alone. The detector is the built-in gesture-detector, or
// the description in $DIVERLINK_GESTURE_DETECTOR.

#include <cstdlib>
#include <memory>
#include <string>
#include <vector>

#include "bench/frames.h"
#include "benchmark/benchmark.h"
#include "opencv2/core/utility.hpp"
#include "opencv2/imgcodecs.hpp"
#include "perception/builtin_models.h"
#include "perception/detector_gesture_recognizer.h"
#include "perception/region_gesture_recognizer.h"
#include "sim/scenario.pb.h"

namespace diverlink {
namespace {

// A diver 2 m away in the pool holding a token, as the camera sends it.
const std::vector<uchar>& Jpeg() {
  static const std::vector<uchar>* jpeg = [] {
    sim::Scenario s;
    s.set_preset("pool");
    s.set_seed(11);
    s.set_frames(20);
    s.mutable_camera()->mutable_position()->set_z(-1.5f);
    sim::Signer* signer = s.add_signer();
    signer->set_distance_m(2.0f);
    signer->set_instruction("STOP HOVER GO");
    signer->set_lead_in_frames(0);
    signer->set_hold_frames(14);
    return new std::vector<uchar>(bench::RenderJpeg(s, 7));
  }();
  return *jpeg;
}

perception::RegionGestureOptions Options() {
  perception::RegionGestureOptions options;
  options.regions.colours = *perception::HandColourPresets(
      std::vector<std::string>{"skin-air", "skin-water"});
  return options;
}

// Per iteration: the JPEG decoded and recognised.
template <typename Recognizer>
void DecodeAndRecognize(
    benchmark::State& state,
    absl::StatusOr<std::unique_ptr<Recognizer>> recognizer) {
  if (!recognizer.ok()) {
    state.SkipWithError(std::string(recognizer.status().message()).c_str());
    return;
  }
  int64_t hands = 0;
  absl::Time t = absl::UnixEpoch();
  for (auto _ : state) {
    const cv::Mat image = cv::imdecode(Jpeg(), cv::IMREAD_COLOR);
    auto found = (*recognizer)->Recognize(image, t);
    hands += found.ok() ? static_cast<int64_t>(found->size()) : 0;
    t += absl::Milliseconds(100);
  }
  state.counters["frames/s"] = benchmark::Counter(
      static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.counters["hands"] =
      static_cast<double>(hands) / static_cast<double>(state.iterations());
}

void BM_RegionCnnDecodeAndRecognize(benchmark::State& state) {
  cv::setNumThreads(1);
  auto model =
      perception::LoadBuiltinDetectorModel(perception::kDefaultGestureModel);
  auto bank = perception::BuiltinContourBank();
  if (!model.ok() || !bank.ok()) {
    state.SkipWithError("cannot load the built-in gesture model or bank");
    return;
  }
  DecodeAndRecognize(state, perception::RegionGestureRecognizer::Create(
                                Options(), *bank, *model));
}
BENCHMARK(BM_RegionCnnDecodeAndRecognize)->Unit(benchmark::kMillisecond);

absl::StatusOr<std::shared_ptr<const perception::LoadedDetectorModel>>
GestureDetector() {
  const char* path = std::getenv("DIVERLINK_GESTURE_DETECTOR");
  return path != nullptr && *path != '\0'
             ? perception::LoadDetectorModel(path)
             : perception::LoadBuiltinDetectorModel(
                   perception::kDefaultGestureDetector);
}

void BM_DetectorDecodeAndRecognize(benchmark::State& state) {
  cv::setNumThreads(1);
  auto model = GestureDetector();
  if (!model.ok()) {
    state.SkipWithError(std::string(model.status().message()).c_str());
    return;
  }
  DecodeAndRecognize(state,
                     perception::DetectorGestureRecognizer::Create({}, *model));
}
BENCHMARK(BM_DetectorDecodeAndRecognize)->Unit(benchmark::kMillisecond);

// The server's default: the detector's hands re-read by the 32x32 CNN, each
// as seen and mirrored (mirror:1, the default) or as seen only (mirror:0).
void BM_DetectorCnnDecodeAndRecognize(benchmark::State& state) {
  cv::setNumThreads(1);
  auto model = GestureDetector();
  auto cnn =
      perception::LoadBuiltinDetectorModel(perception::kDefaultGestureModel);
  if (!model.ok() || !cnn.ok()) {
    state.SkipWithError("cannot load the gesture detector or the CNN");
    return;
  }
  perception::DetectorGestureOptions options;
  if (state.range(0) == 0) options.reading = perception::HandReading::kAsSeen;
  DecodeAndRecognize(state, perception::DetectorGestureRecognizer::Create(
                                options, *model, *cnn));
}
BENCHMARK(BM_DetectorCnnDecodeAndRecognize)
    ->ArgName("mirror")
    ->Arg(1)
    ->Arg(0)
    ->Unit(benchmark::kMillisecond);

void BM_RegionSelectionOnly(benchmark::State& state) {
  cv::setNumThreads(1);
  auto bank = perception::BuiltinContourBank();
  if (!bank.ok()) {
    state.SkipWithError("cannot load the built-in contour bank");
    return;
  }
  perception::HandRegionSelector selector(Options().regions, *bank);
  const cv::Mat image = cv::imdecode(Jpeg(), cv::IMREAD_COLOR);
  int64_t regions = 0;
  for (auto _ : state) {
    auto found = selector.Select(image, absl::UnixEpoch());
    regions += found.ok() ? static_cast<int64_t>(found->size()) : 0;
  }
  state.counters["regions"] =
      static_cast<double>(regions) / static_cast<double>(state.iterations());
}
BENCHMARK(BM_RegionSelectionOnly)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace diverlink

BENCHMARK_MAIN();
