// SPDX-License-Identifier: Apache-2.0
//
// diverlink-bench: load and soak runs against a real diverlinkd that it
// starts (the binary beside it, on a free loopback port).
//
//   diverlink-bench load [--sessions=32] [--fps=10] [--seconds=20]
//                        [--aligned] [--analysis_slots=K] [--nogestures]
//       N sessions, each on its own connection, stream 640x480 JPEG frames
//       rendered by the sim at F frames/s (paced by the clock, not by the
//       results), with the server's default detectors on (--nogestures:
//       the default diver detector alone). Each session's
//       camera starts at its own random point of the frame interval, as
//       independent robots' cameras do; --aligned starts them all at once,
//       so that every frame interval begins with a burst of N. Reports
//       throughput, send-to-result latency (p50/p99/max), frames the
//       server dropped (latest frame wins), the server's CPU and RSS, and
//       checks that no result is lost or out of order.
//   diverlink-bench soak [--cycles=1000]
//       Connect, stream five frames, and vanish without closing (as a
//       killed pilot does), again and again; the server frees each session
//       after its TTL. Reports the server's RSS after warm-up and at the
//       end, once every session has expired.
//
// Exits 1 when a result was lost or reordered, or a stream failed.

#include <signal.h>

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <fstream>
#include <memory>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/time/clock.h"
#include "common/proto_time.h"
#include "diverlink/v1/diverlink.grpc.pb.h"
#include "grpcpp/grpcpp.h"
#include "opencv2/imgcodecs.hpp"
#include "sim/renderer.h"
#include "sim/simulation.h"
#include "tests/server_process.h"

ABSL_FLAG(int, sessions, 32, "load: concurrent sessions.");
ABSL_FLAG(double, fps, 10, "load: frames per second per session.");
ABSL_FLAG(double, seconds, 20, "load: how long each session streams.");
ABSL_FLAG(bool, aligned, false,
          "load: every session's camera ticks at the same instant.");
ABSL_FLAG(bool, gestures, true,
          "load: run the server's default gesture recognizer too (false: "
          "the diver detector alone).");
ABSL_FLAG(uint32_t, seed, 1, "load: seed of the cameras' random phases.");
ABSL_FLAG(int, analysis_slots, 0,
          "load: the server's analysis_slots (0: its default).");
ABSL_FLAG(int, cycles, 1000, "soak: connect/stream/vanish cycles.");

namespace diverlink::bench {
namespace {

constexpr char kScenario[] =
    DIVERLINK_SOURCE_DIR "/config/scenarios/pool-swimmer.textproto";

// JPEG frames of a swimming diver, shared by every session.
std::vector<std::string> SimFrames(int count) {
  auto scenario = sim::Simulation::LoadScenario(kScenario);
  auto simulation = sim::Simulation::Create(*scenario);
  sim::Renderer renderer(simulation->intrinsics(), simulation->environment());
  std::vector<std::string> frames;
  for (int i = 0; i < count; ++i) {
    std::vector<uchar> jpeg;
    cv::imencode(".jpg", renderer.Render(simulation->At(i), i, nullptr), jpeg,
                 {cv::IMWRITE_JPEG_QUALITY, 85});
    frames.emplace_back(jpeg.begin(), jpeg.end());
  }
  return frames;
}

// A channel with its own TCP connection, as each robot has.
std::unique_ptr<v1::DiverLink::Stub> NewStub(const std::string& address) {
  grpc::ChannelArguments args;
  args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
  return v1::DiverLink::NewStub(grpc::CreateCustomChannel(
      address, grpc::InsecureChannelCredentials(), args));
}

// From /proc/PID: resident memory (kB) and CPU seconds used.
struct ProcessUsage {
  long rss_kb = 0;
  long peak_rss_kb = 0;
  double cpu_s = 0;
};

ProcessUsage Usage(pid_t pid) {
  ProcessUsage u;
  std::ifstream status(absl::StrCat("/proc/", pid, "/status"));
  for (std::string line; std::getline(status, line);) {
    if (line.rfind("VmRSS:", 0) == 0) u.rss_kb = std::stol(line.substr(6));
    if (line.rfind("VmHWM:", 0) == 0) u.peak_rss_kb = std::stol(line.substr(6));
  }
  std::ifstream stat(absl::StrCat("/proc/", pid, "/stat"));
  std::string text((std::istreambuf_iterator<char>(stat)),
                   std::istreambuf_iterator<char>());
  // Fields after the command name, which may hold spaces: utime is the
  // 14th field, stime the 15th.
  std::istringstream fields(text.substr(text.rfind(')') + 2));
  std::string field;
  long ticks = 0;
  for (int i = 3; i <= 15 && fields >> field; ++i) {
    if (i == 14 || i == 15) ticks += std::stol(field);
  }
  u.cpu_s = static_cast<double>(ticks) / sysconf(_SC_CLK_TCK);
  return u;
}

v1::StreamSessionRequest OpenRequest(const std::string& id) {
  v1::StreamSessionRequest request;
  request.mutable_open()->set_session_id(id);
  request.mutable_open()->mutable_robot()->set_robot_id(id);
  if (!absl::GetFlag(FLAGS_gestures)) {
    request.mutable_open()->mutable_pipelines()->set_gesture_recognizer(
        v1::GESTURE_RECOGNIZER_NONE);
  }
  return request;
}

v1::StreamSessionRequest FrameRequest(uint64_t sequence,
                                      const std::string& jpeg) {
  v1::StreamSessionRequest request;
  v1::Frame* frame = request.mutable_frame();
  frame->set_sequence(sequence);
  ToProto(absl::Now(), *frame->mutable_capture_time());
  frame->mutable_image()->set_encoding(v1::Image::JPEG);
  frame->mutable_image()->set_data(jpeg);
  return request;
}

double Milliseconds(const google::protobuf::Duration& d) {
  return d.seconds() * 1e3 + d.nanos() / 1e6;
}

struct SessionTally {
  int64_t sent = 0;
  int64_t results = 0;
  int64_t dropped = 0;
  int64_t reordered = 0;
  bool failed = false;
  std::vector<double> latency_ms;
  // The server's own stage timings (v1::Timings), per result.
  std::vector<double> decode_ms, detect_ms, gestures_ms, server_ms;
};

// Streams frames due from `first_due` on, 1/fps apart.
void StreamOne(const std::string& address, const std::string& id,
               const std::vector<std::string>& frames, double fps,
               absl::Time first_due, absl::Duration duration,
               SessionTally& tally) {
  auto stub = NewStub(address);
  grpc::ClientContext context;
  auto stream = stub->StreamSession(&context);
  v1::StreamSessionResponse response;
  if (!stream->Write(OpenRequest(id)) || !stream->Read(&response) ||
      !response.has_opened()) {
    tally.failed = true;
    return;
  }
  const int64_t total =
      static_cast<int64_t>(absl::ToDoubleSeconds(duration) * fps);
  std::vector<absl::Time> sent_at(static_cast<size_t>(total) + 1);
  std::thread writer([&] {
    for (int64_t k = 1; k <= total; ++k) {
      const absl::Time due = first_due + absl::Seconds((k - 1) / fps);
      absl::SleepFor(due - absl::Now());
      sent_at[static_cast<size_t>(k)] = absl::Now();
      if (!stream->Write(
              FrameRequest(static_cast<uint64_t>(k),
                           frames[static_cast<size_t>(k) % frames.size()]))) {
        break;
      }
      ++tally.sent;
    }
    stream->WritesDone();
  });
  uint64_t last = 0;
  while (stream->Read(&response)) {
    const v1::FrameResult& r = response.result();
    const absl::Time now = absl::Now();
    if (r.sequence() <= last) ++tally.reordered;
    last = r.sequence();
    ++tally.results;
    tally.dropped += r.dropped_frames();
    tally.latency_ms.push_back(
        absl::ToDoubleMilliseconds(now - sent_at[r.sequence()]));
    tally.decode_ms.push_back(Milliseconds(r.timings().image_decode()));
    tally.detect_ms.push_back(Milliseconds(r.timings().diver_detection()));
    tally.gestures_ms.push_back(
        Milliseconds(r.timings().gesture_recognition()));
    tally.server_ms.push_back(Milliseconds(r.timings().total()));
  }
  writer.join();
  if (!stream->Finish().ok()) tally.failed = true;
}

void Append(const std::vector<double>& from, std::vector<double>& to) {
  to.insert(to.end(), from.begin(), from.end());
}

double Percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1,
                    static_cast<size_t>(p * (v.size() - 1) + 0.5))];
}

int Load(testing::ServerProcess& server) {
  const int sessions = absl::GetFlag(FLAGS_sessions);
  const double fps = absl::GetFlag(FLAGS_fps);
  const absl::Duration duration = absl::Seconds(absl::GetFlag(FLAGS_seconds));
  const std::vector<std::string> frames = SimFrames(30);
  std::vector<SessionTally> tallies(static_cast<size_t>(sessions));
  // Every session has opened before the first frame is due.
  const absl::Time first_due = absl::Now() + absl::Seconds(2);
  std::mt19937 random(absl::GetFlag(FLAGS_seed));
  std::uniform_real_distribution<double> phase(0, 1 / fps);
  const bool aligned = absl::GetFlag(FLAGS_aligned);
  std::vector<std::thread> threads;
  for (int i = 0; i < sessions; ++i) {
    const absl::Time due = first_due + (aligned ? absl::ZeroDuration()
                                                : absl::Seconds(phase(random)));
    threads.emplace_back([&, i, due] {
      StreamOne(server.address(), absl::StrCat("load-", i), frames, fps, due,
                duration, tallies[static_cast<size_t>(i)]);
    });
  }
  // Rates count from the first frame, not the opens.
  absl::SleepFor(first_due - absl::Now());
  const ProcessUsage before = Usage(server.pid());
  const absl::Time start = absl::Now();
  for (std::thread& t : threads) t.join();
  const double wall_s = absl::ToDoubleSeconds(absl::Now() - start);
  const ProcessUsage after = Usage(server.pid());

  SessionTally all;
  int failed = 0;
  for (const SessionTally& t : tallies) {
    all.sent += t.sent;
    all.results += t.results;
    all.dropped += t.dropped;
    all.reordered += t.reordered;
    failed += t.failed;
    Append(t.latency_ms, all.latency_ms);
    Append(t.decode_ms, all.decode_ms);
    Append(t.detect_ms, all.detect_ms);
    Append(t.gestures_ms, all.gestures_ms);
    Append(t.server_ms, all.server_ms);
  }
  const int64_t lost = all.sent - all.results - all.dropped;
  std::printf(
      "load: %d sessions x %.0f frames/s for %.0f s (640x480 JPEG, %s, "
      "cameras %s)\n"
      "  sent %lld, results %lld (%.1f/s), dropped by the server %lld "
      "(%.1f %%), lost %lld, out of order %lld, failed streams %d\n"
      "  latency send-to-result: p50 %.1f ms, p99 %.1f ms, max %.1f ms\n"
      "  server stages, p50 (wall clock): decode %.2f ms, diver detection "
      "%.2f ms, gestures %.2f ms; arrival to result %.1f ms\n"
      "  server: CPU %.2f cores, RSS %ld MB (peak %ld MB)\n",
      sessions, fps, absl::ToDoubleSeconds(duration),
      absl::GetFlag(FLAGS_gestures) ? "default detectors"
                                    : "default diver detector, no gestures",
      aligned ? "ticking together" : "at random phases",
      static_cast<long long>(all.sent), static_cast<long long>(all.results),
      all.results / wall_s, static_cast<long long>(all.dropped),
      all.sent > 0 ? 100.0 * all.dropped / all.sent : 0.0,
      static_cast<long long>(lost), static_cast<long long>(all.reordered),
      failed, Percentile(all.latency_ms, 0.5), Percentile(all.latency_ms, 0.99),
      Percentile(all.latency_ms, 1.0), Percentile(all.decode_ms, 0.5),
      Percentile(all.detect_ms, 0.5), Percentile(all.gestures_ms, 0.5),
      Percentile(all.server_ms, 0.5), (after.cpu_s - before.cpu_s) / wall_s,
      after.rss_kb / 1024, after.peak_rss_kb / 1024);
  return lost == 0 && all.reordered == 0 && failed == 0 ? 0 : 1;
}

int Soak(testing::ServerProcess& server) {
  const int cycles = absl::GetFlag(FLAGS_cycles);
  const std::vector<std::string> frames = SimFrames(5);
  long warm_rss = 0;
  int failed = 0;
  std::string series;  // RSS every tenth of the run.
  for (int c = 1; c <= cycles; ++c) {
    auto stub = NewStub(server.address());
    grpc::ClientContext context;
    auto stream = stub->StreamSession(&context);
    v1::StreamSessionResponse response;
    bool ok = stream->Write(OpenRequest(absl::StrCat("soak-", c))) &&
              stream->Read(&response) && response.has_opened();
    for (size_t f = 0; ok && f < frames.size(); ++f) {
      ok = stream->Write(FrameRequest(f + 1, frames[f])) &&
           stream->Read(&response);
    }
    failed += !ok;
    // Vanish mid-stream, as a killed pilot does.
    context.TryCancel();
    (void)stream->Finish();
    if (c % std::max(1, cycles / 10) == 0) {
      const long rss = Usage(server.pid()).rss_kb;
      if (warm_rss == 0) warm_rss = rss;
      absl::StrAppend(&series, series.empty() ? "" : " ", rss / 1024);
    }
  }
  // Every session has outlived its TTL and the reaper has run.
  absl::SleepFor(absl::Seconds(3));
  auto stub = NewStub(server.address());
  grpc::ClientContext context;
  v1::ListSessionsResponse live;
  (void)stub->ListSessions(&context, v1::ListSessionsRequest(), &live);
  const ProcessUsage end = Usage(server.pid());
  std::printf(
      "soak: %d cycles of connect, 5 JPEG frames, vanish (session_ttl 1 s)\n"
      "  failed cycles %d; live sessions at the end %d\n"
      "  server RSS after %d cycles %ld MB, after %d cycles %ld MB (%+.1f %%); "
      "peak %ld MB\n"
      "  RSS every %d cycles (MB): %s\n",
      cycles, failed, live.sessions_size(), cycles / 10, warm_rss / 1024,
      cycles, end.rss_kb / 1024,
      warm_rss > 0 ? 100.0 * (end.rss_kb - warm_rss) / warm_rss : 0.0,
      end.peak_rss_kb / 1024, std::max(1, cycles / 10), series.c_str());
  return failed == 0 && live.sessions_size() == 0 ? 0 : 1;
}

}  // namespace
}  // namespace diverlink::bench

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage(
      "diverlink-bench load|soak [flags]: load and soak runs against a "
      "diverlinkd it starts.");
  const std::vector<char*> args = absl::ParseCommandLine(argc, argv);
  const std::string mode = args.size() == 2 ? args[1] : "";
  if (mode != "load" && mode != "soak") {
    std::fprintf(stderr, "usage: diverlink-bench load|soak [flags]\n");
    return 2;
  }
  // The soak's sessions must expire within the run.
  std::vector<std::string> server_args = {"--max_sessions=256"};
  if (mode == "soak") server_args.push_back("--session_ttl=1s");
  if (const int slots = absl::GetFlag(FLAGS_analysis_slots); slots > 0)
    server_args.push_back(absl::StrCat("--analysis_slots=", slots));
  auto server = diverlink::testing::ServerProcess::Start(server_args);
  if (!server.ok()) {
    std::fprintf(stderr, "diverlink-bench: %s\n",
                 server.status().ToString().c_str());
    return 1;
  }
  const int code = mode == "load" ? diverlink::bench::Load(**server)
                                  : diverlink::bench::Soak(**server);
  (*server)->Stop();
  return code;
}
