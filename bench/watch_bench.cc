// SPDX-License-Identifier: Apache-2.0
//
// What a watcher costs the robot's stream: WatchQueue::Push for a result
// alone (BM_WatchPush/0), and for one with a preview due (/1: the resize,
// on the robot's thread), against Pop's JPEG encoding (on the watch's own
// thread).

#include <optional>

#include "benchmark/benchmark.h"
#include "common/proto_time.h"
#include "opencv2/core.hpp"
#include "server/watch_queue.h"

namespace diverlink::server {
namespace {

cv::Mat Frame() {
  cv::Mat image(480, 640, CV_8UC3);
  cv::randu(image, 0, 255);
  return image;
}

v1::FrameResult ResultAt(int64_t i) {
  v1::FrameResult result;
  result.set_sequence(static_cast<uint64_t>(i));
  ToProto(absl::FromUnixMillis(i * 1000), *result.mutable_capture_time());
  return result;
}

// Frames a second apart; with previews at 2 fps (Arg 1) every push
// resizes, without (Arg 0) it only queues the result.
void BM_WatchPush(benchmark::State& state) {
  const cv::Mat image = Frame();
  WatchQueue queue(64, state.range(0)
                           ? std::optional<PreviewSettings>(PreviewSettings{})
                           : std::nullopt);
  v1::WatchSessionResponse out;
  int64_t i = 0;
  for (auto _ : state) {
    queue.Push(ResultAt(++i), image);
    state.PauseTiming();
    queue.Pop(absl::ZeroDuration(), out);
    state.ResumeTiming();
  }
}
BENCHMARK(BM_WatchPush)->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);

void BM_WatchPopEncodesPreview(benchmark::State& state) {
  const cv::Mat image = Frame();
  WatchQueue queue(64, PreviewSettings{});
  v1::WatchSessionResponse out;
  int64_t i = 0;
  for (auto _ : state) {
    state.PauseTiming();
    queue.Push(ResultAt(++i), image);
    state.ResumeTiming();
    queue.Pop(absl::ZeroDuration(), out);
    benchmark::DoNotOptimize(out.preview_jpeg().size());
  }
}
BENCHMARK(BM_WatchPopEncodesPreview)->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace diverlink::server

BENCHMARK_MAIN();
