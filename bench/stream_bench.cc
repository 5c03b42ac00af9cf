// SPDX-License-Identifier: Apache-2.0
//
// End-to-end measurements against an in-process diverlinkd
// (server::DiverLinkServer, a real gRPC server on 127.0.0.1, default options
// otherwise), started once for the process. The streams' frames carry
// client tokens only (no image), so they measure gRPC, the session and the
// decoder, not image decoding or any detector.
//
//   BM_TokenStreamRoundTrip    one session, lockstep Send() of one frame at
//                              a time; p50/p99 round-trip latency and frames/s.
//   BM_SixteenSessionsAt30Fps  16 sessions, each on its own connection,
//                              streaming the scripted six test instructions
//                              at 30 frames/s paced by the wall clock, with
//                              a writer and a reader thread per session;
//                              checks that no result is lost or reordered
//                              and that the instructions decode.
//   BM_AnalyzeImage            one AnalyzeImage call at a time with a
//                              640x480 JPEG of a diver (the only benchmark
//                              here that decodes an image and runs the
//                              detectors): the server's default pipelines,
//                              and the diver detector alone.
//
// The server's log lines go to stderr; run with 2>/dev/null to hide them.

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "bench/frames.h"
#include "benchmark/benchmark.h"
#include "client/scripted_session.h"
#include "client/session_stream.h"
#include "diverlink/v1/diverlink.grpc.pb.h"
#include "google/protobuf/util/time_util.h"
#include "grpcpp/grpcpp.h"
#include "server/options.h"
#include "server/server.h"

namespace diverlink::bench {
namespace {

using Clock = std::chrono::steady_clock;

// The address of the process's server, set by main() before any benchmark.
std::string& ServerAddress() {
  static std::string* address = new std::string();
  return *address;
}

// A channel with its own TCP connection, as each robot has (gRPC otherwise
// shares one connection between channels with the same target and args).
std::shared_ptr<grpc::Channel> NewChannel() {
  grpc::ChannelArguments args;
  args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
  return grpc::CreateCustomChannel(ServerAddress(),
                                   grpc::InsecureChannelCredentials(), args);
}

// Frees a session at once instead of leaving it detached for session_ttl,
// so that repetitions never reach max_sessions.
void CloseSession(v1::DiverLink::Stub& stub, const std::string& id) {
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() +
                       std::chrono::seconds(5));
  v1::CloseSessionRequest request;
  request.set_name(absl::StrCat("sessions/", id));
  google::protobuf::Empty response;
  const grpc::Status status = stub.CloseSession(&context, request, &response);
  if (!status.ok()) {
    std::fprintf(stderr, "stream_bench: CloseSession(%s): %s\n", id.c_str(),
                 status.error_message().c_str());
  }
}

// Nearest-rank percentile (0 < p <= 100); reorders `values`.
double Percentile(std::vector<double>& values, double p) {
  if (values.empty()) return 0.0;
  const size_t n = values.size();
  size_t rank =
      static_cast<size_t>(std::ceil(p / 100.0 * static_cast<double>(n)));
  rank = std::clamp<size_t>(rank, 1, n);
  std::nth_element(values.begin(),
                   values.begin() + static_cast<ptrdiff_t>(rank - 1),
                   values.end());
  return values[rank - 1];
}

double Microseconds(Clock::duration d) {
  return std::chrono::duration<double, std::micro>(d).count();
}

// Frame `k` (from 0) of a session that cycles through `script`: the scripted
// token, sequence k + 1 and a capture time `period` after the previous one.
void FrameAt(const std::vector<v1::Frame>& script, int64_t k, absl::Time start,
             absl::Duration period, v1::Frame& out) {
  out = script[static_cast<size_t>(k) % script.size()];
  out.set_sequence(static_cast<uint64_t>(k) + 1);
  *out.mutable_capture_time() =
      google::protobuf::util::TimeUtil::NanosecondsToTimestamp(
          absl::ToUnixNanos(start + period * k));
}

// The instruction texts a session that sends the first `frames` frames of
// the cycled script must decode. ScriptFrames shows each token after 3
// transition frames for hold + 2 frames; the end token is accepted (and the
// instruction emitted) on its hold-th frame.
std::vector<std::string> ExpectedTexts(
    const std::vector<client::ScriptedInstruction>& script, int hold,
    int64_t frames) {
  std::vector<std::string> texts;
  const int64_t per_token = hold + 5;
  int64_t block = 0;
  while (!script.empty()) {
    for (const client::ScriptedInstruction& i : script) {
      const int64_t tokens = static_cast<int64_t>(i.tokens.size());
      const int64_t emitted_at =
          block + (tokens - 1) * per_token + 3 + hold - 1;
      if (emitted_at >= frames) return texts;
      texts.push_back(i.expected_text);
      block += tokens * per_token;
    }
  }
  return texts;
}

int64_t ScriptLength(const std::vector<client::ScriptedInstruction>& script,
                     int hold) {
  int64_t frames = 0;
  for (const auto& i : script) {
    frames += static_cast<int64_t>(i.tokens.size()) * (hold + 5);
  }
  return frames;
}

// ---------------------------------------------------------------------------

void BM_TokenStreamRoundTrip(benchmark::State& state) {
  std::shared_ptr<grpc::Channel> channel = NewChannel();
  std::unique_ptr<v1::DiverLink::Stub> stub = v1::DiverLink::NewStub(channel);
  v1::OpenSession open;
  open.mutable_robot()->set_robot_id("bench-round-trip");
  auto stream = client::SessionStream::Open(*stub, open, absl::Minutes(30));
  if (!stream.ok()) {
    state.SkipWithError(
        absl::StrCat("open: ", stream.status().ToString()).c_str());
    return;
  }
  const std::string id = (*stream)->opened().session().session_id();
  client::ScriptOptions options;
  options.hold_frames = static_cast<int>(
      (*stream)->opened().session().decoder_config().hold_frames());
  const std::vector<v1::Frame> script =
      client::ScriptFrames(client::SixTestInstructions(), options);
  const absl::Duration period = absl::Seconds(1.0 / options.fps);
  const absl::Time start = absl::Now();

  std::vector<double> latencies_us;
  latencies_us.reserve(static_cast<size_t>(state.max_iterations));
  int64_t instructions = 0;
  int64_t k = 0;
  v1::Frame frame;
  for (auto _ : state) {
    FrameAt(script, k++, start, period, frame);
    const Clock::time_point sent = Clock::now();
    absl::StatusOr<v1::FrameResult> result = (*stream)->Send(frame);
    const Clock::time_point received = Clock::now();
    if (!result.ok()) {
      state.SkipWithError(
          absl::StrCat("send: ", result.status().ToString()).c_str());
      break;
    }
    if (result->sequence() != frame.sequence() ||
        result->status().code() != 0) {
      state.SkipWithError(absl::StrCat("frame ", frame.sequence(),
                                       ": result for ", result->sequence(),
                                       ", status ", result->status().code(),
                                       " ", result->status().message())
                              .c_str());
      break;
    }
    if (result->has_instruction()) ++instructions;
    latencies_us.push_back(Microseconds(received - sent));
  }
  if (absl::Status s = (*stream)->Finish();
      !s.ok() && !state.error_occurred()) {
    state.SkipWithError(absl::StrCat("finish: ", s.ToString()).c_str());
  }
  stream->reset();
  CloseSession(*stub, id);

  state.SetItemsProcessed(static_cast<int64_t>(latencies_us.size()));
  state.counters["instructions"] = static_cast<double>(instructions);
  state.counters["p50_us"] = Percentile(latencies_us, 50);
  state.counters["p99_us"] = Percentile(latencies_us, 99);
}
BENCHMARK(BM_TokenStreamRoundTrip)
    ->Iterations(20000)
    ->Unit(benchmark::kMicrosecond)
    ->UseRealTime();

// ---------------------------------------------------------------------------

constexpr int kSessions = 16;
constexpr double kFps = 30.0;
constexpr absl::Duration kStreamDuration = absl::Seconds(10);

struct SessionRun {
  std::shared_ptr<grpc::Channel> channel;
  std::unique_ptr<v1::DiverLink::Stub> stub;
  std::unique_ptr<client::SessionStream> stream;
  std::string id;
  std::vector<v1::Frame> frames;  // All frames this session sends.
  // Send time of frame k (steady clock, ns), written by the writer thread
  // just before the frame is written, read by the reader thread.
  std::vector<std::atomic<int64_t>> sent_ns;

  // Written by the writer thread.
  int64_t frames_sent = 0;
  // How late each frame was sent after its scheduled time: the writer's
  // wake-up delay, which shows how much the machine itself stalls.
  std::vector<double> pacing_late_us;
  bool write_failed = false;
  // Written by the reader thread.
  std::vector<uint64_t> sequences;  // Of the results, in arrival order.
  std::vector<double> latencies_us;
  std::vector<std::string> instructions;
  int64_t frame_errors = 0;  // Results with a non-OK status, unknown sequence.
  Clock::time_point first_result;
  Clock::time_point last_result;
  bool read_failed = false;
};

void Writer(SessionRun& run, Clock::time_point start, Clock::duration period) {
  for (size_t k = 0; k < run.frames.size(); ++k) {
    const Clock::time_point due = start + period * static_cast<int64_t>(k);
    std::this_thread::sleep_until(due);
    const Clock::time_point now = Clock::now();
    run.pacing_late_us.push_back(Microseconds(now - due));
    run.sent_ns[k].store(now.time_since_epoch().count(),
                         std::memory_order_release);
    if (!run.stream->Write(run.frames[k])) {
      run.write_failed = true;
      return;
    }
    ++run.frames_sent;
  }
}

void Reader(SessionRun& run) {
  const size_t n = run.frames.size();
  v1::FrameResult result;
  while (run.sequences.size() < n) {
    if (!run.stream->Read(result)) {
      run.read_failed = true;
      return;
    }
    const Clock::time_point now = Clock::now();
    if (run.sequences.empty()) run.first_result = now;
    run.last_result = now;
    run.sequences.push_back(result.sequence());
    if (result.status().code() != 0 || result.sequence() < 1 ||
        result.sequence() > n) {
      ++run.frame_errors;
      continue;
    }
    const int64_t sent =
        run.sent_ns[result.sequence() - 1].load(std::memory_order_acquire);
    if (sent != 0) {
      run.latencies_us.push_back(
          Microseconds(now - Clock::time_point(Clock::duration(sent))));
    }
    if (result.has_instruction())
      run.instructions.push_back(result.instruction().text());
  }
}

void BM_SixteenSessionsAt30Fps(benchmark::State& state) {
  const std::vector<client::ScriptedInstruction> script =
      client::SixTestInstructions();
  const int64_t frames_per_session = static_cast<int64_t>(
      std::llround(absl::ToDoubleSeconds(kStreamDuration) * kFps));
  const absl::Duration period = absl::Seconds(1.0 / kFps);

  // Not timed: open the sessions, each on its own connection.
  std::vector<std::unique_ptr<SessionRun>> runs;
  int hold = 0;
  for (int s = 0; s < kSessions; ++s) {
    auto run = std::make_unique<SessionRun>();
    run->channel = NewChannel();
    run->stub = v1::DiverLink::NewStub(run->channel);
    v1::OpenSession open;
    open.mutable_robot()->set_robot_id(absl::StrCat("bench-robot-", s));
    open.mutable_robot()->mutable_camera()->set_fps(static_cast<float>(kFps));
    // The deadline ends a stream whose results never all come back.
    auto stream = client::SessionStream::Open(
        *run->stub, open, kStreamDuration + absl::Seconds(20));
    if (!stream.ok()) {
      state.SkipWithError(
          absl::StrCat("open session ", s, ": ", stream.status().ToString())
              .c_str());
      for (auto& r : runs) CloseSession(*r->stub, r->id);
      return;
    }
    run->stream = *std::move(stream);
    run->id = run->stream->opened().session().session_id();
    hold = static_cast<int>(
        run->stream->opened().session().decoder_config().hold_frames());
    client::ScriptOptions options;
    options.hold_frames = hold;
    options.fps = kFps;
    const std::vector<v1::Frame> cycle = client::ScriptFrames(script, options);
    if (static_cast<int64_t>(cycle.size()) != ScriptLength(script, hold)) {
      state.SkipWithError(
          "ScriptFrames no longer has the layout ExpectedTexts assumes");
      run->stream.reset();
      runs.push_back(std::move(run));
      for (auto& r : runs) CloseSession(*r->stub, r->id);
      return;
    }
    const absl::Time capture_start = absl::Now();
    run->frames.resize(static_cast<size_t>(frames_per_session));
    for (int64_t k = 0; k < frames_per_session; ++k) {
      FrameAt(cycle, k, capture_start, period,
              run->frames[static_cast<size_t>(k)]);
    }
    run->sent_ns = std::vector<std::atomic<int64_t>>(run->frames.size());
    run->sequences.reserve(run->frames.size());
    run->latencies_us.reserve(run->frames.size());
    run->pacing_late_us.reserve(run->frames.size());
    runs.push_back(std::move(run));
  }
  const std::vector<std::string> expected =
      ExpectedTexts(script, hold, frames_per_session);

  for (auto _ : state) {
    // Every session sends at the same instants: the whole fleet's frames
    // arrive as a burst (the worst case for latency).
    const Clock::time_point start =
        Clock::now() + std::chrono::milliseconds(100);
    const Clock::duration clock_period =
        std::chrono::duration_cast<Clock::duration>(
            absl::ToChronoNanoseconds(period));
    std::vector<std::thread> threads;
    for (auto& run : runs) {
      threads.emplace_back(Writer, std::ref(*run), start, clock_period);
      threads.emplace_back(Reader, std::ref(*run));
    }
    for (std::thread& t : threads) t.join();
  }

  int64_t frames_total = 0, results_total = 0, lost = 0, reordered = 0;
  int64_t instructions = 0, frame_errors = 0, instruction_errors = 0,
          broken = 0;
  double min_fps = 0.0;
  std::vector<double> latencies_us;
  std::vector<double> pacing_late_us;
  for (size_t s = 0; s < runs.size(); ++s) {
    SessionRun& run = *runs[s];
    frames_total += run.frames_sent;
    results_total += static_cast<int64_t>(run.sequences.size());
    // Lost: a sent frame with no result. Reordered: a result whose sequence
    // is not after the previous one's.
    std::vector<bool> seen(run.frames.size(), false);
    for (size_t i = 0; i < run.sequences.size(); ++i) {
      const uint64_t seq = run.sequences[i];
      if (seq >= 1 && seq <= run.frames.size()) seen[seq - 1] = true;
      if (i > 0 && seq <= run.sequences[i - 1]) ++reordered;
    }
    for (int64_t k = 0; k < run.frames_sent; ++k) {
      if (!seen[static_cast<size_t>(k)]) ++lost;
    }
    frame_errors += run.frame_errors;
    instructions += static_cast<int64_t>(run.instructions.size());
    if (run.instructions != expected) {
      ++instruction_errors;
      std::string got;
      for (const std::string& t : run.instructions)
        absl::StrAppend(&got, " [", t, "]");
      std::fprintf(stderr, "stream_bench: session %s decoded%s\n",
                   run.id.c_str(), got.c_str());
    }
    const double span =
        std::chrono::duration<double>(run.last_result - run.first_result)
            .count();
    const double fps =
        run.sequences.size() < 2 || span <= 0
            ? 0.0
            : static_cast<double>(run.sequences.size() - 1) / span;
    min_fps = s == 0 ? fps : std::min(min_fps, fps);
    pacing_late_us.insert(pacing_late_us.end(), run.pacing_late_us.begin(),
                          run.pacing_late_us.end());
    latencies_us.insert(latencies_us.end(), run.latencies_us.begin(),
                        run.latencies_us.end());

    const absl::Status status = run.stream->Finish();
    if (run.write_failed || run.read_failed || !status.ok()) {
      ++broken;
      std::fprintf(stderr, "stream_bench: session %s stream ended: %s\n",
                   run.id.c_str(), status.ToString().c_str());
    }
    run.stream.reset();
    CloseSession(*run.stub, run.id);
  }

  state.SetItemsProcessed(results_total);
  state.counters["sessions"] = static_cast<double>(runs.size());
  state.counters["frames_total"] = static_cast<double>(frames_total);
  state.counters["lost"] = static_cast<double>(lost);
  state.counters["reordered"] = static_cast<double>(reordered);
  state.counters["frame_errors"] = static_cast<double>(frame_errors);
  state.counters["broken_streams"] = static_cast<double>(broken);
  state.counters["instructions"] = static_cast<double>(instructions);
  state.counters["instructions_expected"] =
      static_cast<double>(expected.size() * runs.size());
  state.counters["instruction_errors"] =
      static_cast<double>(instruction_errors);
  state.counters["achieved_fps_per_session"] = min_fps;
  state.counters["p50_latency_us"] = Percentile(latencies_us, 50);
  state.counters["p99_latency_us"] = Percentile(latencies_us, 99);
  state.counters["p99_pacing_late_us"] = Percentile(pacing_late_us, 99);
  state.counters["max_latency_us"] =
      latencies_us.empty()
          ? 0.0
          : *std::max_element(latencies_us.begin(), latencies_us.end());
}
BENCHMARK(BM_SixteenSessionsAt30Fps)
    ->Iterations(1)
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond);

// One AnalyzeImage call per iteration, waiting for each answer (as a tool
// that checks single images does). Arg 0: the server's default pipelines
// (the CNN diver detector and region-selection gestures); 1: the diver
// detector alone.
void BM_AnalyzeImage(benchmark::State& state) {
  auto stub = v1::DiverLink::NewStub(NewChannel());
  v1::AnalyzeImageRequest request;
  const std::vector<uint8_t>& jpeg = PoolDiverJpeg();
  request.mutable_image()->set_encoding(v1::Image::JPEG);
  request.mutable_image()->set_data(jpeg.data(), jpeg.size());
  if (state.range(0) == 1) {
    request.mutable_pipelines()->set_gesture_recognizer(
        v1::GESTURE_RECOGNIZER_NONE);
  }
  int64_t with_diver = 0;
  for (auto _ : state) {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() +
                         std::chrono::seconds(10));
    v1::AnalyzeImageResponse response;
    const grpc::Status status =
        stub->AnalyzeImage(&context, request, &response);
    if (!status.ok()) {
      state.SkipWithError(
          absl::StrCat("AnalyzeImage: ", status.error_message()).c_str());
      return;
    }
    with_diver += response.divers_size() > 0;
  }
  state.counters["with_diver"] =
      static_cast<double>(with_diver) / static_cast<double>(state.iterations());
  state.SetLabel(state.range(0) == 0 ? "default pipelines"
                                     : "diver detector only");
}
BENCHMARK(BM_AnalyzeImage)
    ->Arg(0)
    ->Arg(1)
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace diverlink::bench

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  diverlink::server::ServerOptions options;
  options.listen = {"127.0.0.1:0"};
  auto server = diverlink::server::DiverLinkServer::Start(options);
  if (!server.ok()) {
    std::fprintf(stderr, "stream_bench: cannot start the server: %s\n",
                 server.status().ToString().c_str());
    return 1;
  }
  diverlink::bench::ServerAddress() = (*server)->addresses().front();
  benchmark::RunSpecifiedBenchmarks();
  (*server)->Shutdown();
  benchmark::Shutdown();
  return 0;
}
