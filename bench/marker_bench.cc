// SPDX-License-Identifier: Apache-2.0
//
// Reading marker cards: DetectMarkers on a 640x480 frame with one card
// (its marker 80 px wide) and on a frame with none, on the built-in deck
// (AprilTag 36h11).

#include "benchmark/benchmark.h"
#include "opencv2/core.hpp"
#include "opencv2/imgproc.hpp"
#include "perception/markers.h"

namespace diverlink::perception {
namespace {

void BM_DetectMarkers(benchmark::State& state) {
  auto deck = MarkerCardDeck::Builtin();
  if (!deck.ok()) {
    state.SkipWithError("no built-in deck");
    return;
  }
  // One thread, as the server runs each frame (perception_threads).
  cv::setNumThreads(1);
  cv::Mat frame(480, 640, CV_8UC3);
  cv::randu(frame, 40, 140);
  // Smooth it into something like water and floor; raw noise would be the
  // detector's worst case, thousands of candidate contours.
  cv::GaussianBlur(frame, frame, cv::Size(0, 0), 3);
  if (state.range(0) > 0) {
    const cv::Mat card = CardImage(**deck, 2, 80);
    card.copyTo(frame(cv::Rect(280, 180, card.cols, card.rows)));
  }
  size_t found = 0;
  for (auto _ : state) found = DetectMarkers(frame, **deck).size();
  state.counters["markers"] = static_cast<double>(found);
}
BENCHMARK(BM_DetectMarkers)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace diverlink::perception

BENCHMARK_MAIN();
