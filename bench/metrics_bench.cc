// SPDX-License-Identifier: Apache-2.0
//
// What metrics cost: ServerMetrics::RecordResult for one typical frame's
// result (on the stream's thread, every frame), and a whole scrape's
// rendering (on the endpoint's thread).

#include "benchmark/benchmark.h"
#include "common/proto_time.h"
#include "server/server_metrics.h"

namespace diverlink::server {
namespace {

// A processed image with one diver, two hands and one decoder event.
v1::FrameResult TypicalResult() {
  v1::FrameResult result;
  v1::Timings& t = *result.mutable_timings();
  ToProto(absl::Milliseconds(11), *t.mutable_total());
  ToProto(absl::Microseconds(1500), *t.mutable_image_decode());
  ToProto(absl::Milliseconds(6), *t.mutable_diver_detection());
  ToProto(absl::Milliseconds(3), *t.mutable_gesture_recognition());
  ToProto(absl::Microseconds(20), *t.mutable_decoder());
  v1::DiverDetection& diver = *result.add_divers();
  diver.set_object_class(v1::DiverDetection::DIVER);
  diver.set_confidence(0.83f);
  result.add_hands();
  result.add_hands();
  result.add_events()->set_kind(v1::DecoderEvent::TOKEN_ACCEPTED);
  return result;
}

void BM_RecordResult(benchmark::State& state) {
  ServerMetrics metrics([] { return ServerMetrics::SessionCounts{}; },
                        [] { return 0; });
  const v1::FrameResult result = TypicalResult();
  for (auto _ : state) metrics.RecordResult(result);
}
BENCHMARK(BM_RecordResult);

void BM_Render(benchmark::State& state) {
  ServerMetrics metrics(
      [] {
        return ServerMetrics::SessionCounts{3, 1};
      },
      [] { return 2; });
  const v1::FrameResult result = TypicalResult();
  for (int i = 0; i < 1000; ++i) metrics.RecordResult(result);
  size_t bytes = 0;
  for (auto _ : state) {
    const std::string page = metrics.Render();
    bytes = page.size();
    benchmark::DoNotOptimize(page.data());
  }
  state.counters["bytes"] = static_cast<double>(bytes);
}
BENCHMARK(BM_Render);

}  // namespace
}  // namespace diverlink::server

BENCHMARK_MAIN();
