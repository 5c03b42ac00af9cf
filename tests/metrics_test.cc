// SPDX-License-Identifier: Apache-2.0
//
// The metrics registry's text format, and diverlinkd's /metrics endpoint
// counting what a real stream did, exactly; its bad settings; JSON logs.

#include "server/metrics.h"

#include <httplib.h>

#include <fstream>
#include <regex>
#include <string>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "absl/time/clock.h"
#include "client/scripted_session.h"
#include "client/session_stream.h"
#include "gmock/gmock.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "opencv2/core.hpp"
#include "opencv2/imgcodecs.hpp"
#include "tests/server_process.h"

namespace diverlink::server {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

TEST(MetricsRegistryTest, RendersFamiliesOnceWithEscapedLabels) {
  MetricsRegistry metrics;
  Counter& ok =
      metrics.AddCounter("app_frames_total", "Frames.", {{"status", "ok"}});
  Counter& odd = metrics.AddCounter("app_frames_total", "Frames.",
                                    {{"status", "say \"hi\"\\\n"}});
  metrics.AddGauge("app_up", "Up.").Set(1);
  ok.Increment();
  ok.Increment(1234566);
  odd.Increment(0.5);
  EXPECT_EQ(metrics.Render(),
            "# HELP app_frames_total Frames.\n"
            "# TYPE app_frames_total counter\n"
            "app_frames_total{status=\"ok\"} 1234567\n"
            "app_frames_total{status=\"say \\\"hi\\\"\\\\\\n\"} 0.5\n"
            "# HELP app_up Up.\n"
            "# TYPE app_up gauge\n"
            "app_up 1\n");
}

TEST(MetricsRegistryTest, HistogramBucketsAreCumulative) {
  MetricsRegistry metrics;
  Histogram& h = metrics.AddHistogram("app_seconds", "Time.", {0.01, 0.1},
                                      {{"stage", "decode"}});
  h.Observe(0.005);
  h.Observe(0.01);  // Bounds are inclusive.
  h.Observe(0.05);
  h.Observe(3);
  EXPECT_EQ(metrics.Render(),
            "# HELP app_seconds Time.\n"
            "# TYPE app_seconds histogram\n"
            "app_seconds_bucket{stage=\"decode\",le=\"0.01\"} 2\n"
            "app_seconds_bucket{stage=\"decode\",le=\"0.1\"} 3\n"
            "app_seconds_bucket{stage=\"decode\",le=\"+Inf\"} 4\n"
            "app_seconds_sum{stage=\"decode\"} 3.065\n"
            "app_seconds_count{stage=\"decode\"} 4\n");
}

TEST(MetricsRegistryTest, FunctionSeriesAreReadAtEachRender) {
  MetricsRegistry metrics;
  int sessions = 2;
  metrics.AddGaugeFunction("app_sessions", "Sessions.", {},
                           [&] { return sessions; });
  EXPECT_THAT(metrics.Render(), HasSubstr("\napp_sessions 2\n"));
  sessions = 5;
  EXPECT_THAT(metrics.Render(), HasSubstr("\napp_sessions 5\n"));
}

TEST(MetricsRegistryDeathTest, MisuseIsAProgrammingError) {
  MetricsRegistry metrics;
  metrics.AddCounter("app_total", "Total.");
  EXPECT_DEATH(metrics.AddGauge("app_total", "Total."), "two types");
  EXPECT_DEATH(metrics.AddCounter("app_total", "Total."), "added twice");
  EXPECT_DEATH(metrics.AddCounter("2app", "Bad."), "bad metric name");
  EXPECT_DEATH(metrics.AddCounter("app_x", "Bad.", {{"le", "1"}}),
               "bad label name");
}

// The value of `series` (name with labels, as rendered) in a scrape.
double Sample(const std::string& page, const std::string& series) {
  for (absl::string_view line : absl::StrSplit(page, '\n')) {
    if (absl::ConsumePrefix(&line, series) && absl::ConsumePrefix(&line, " ")) {
      double value;
      if (absl::SimpleAtod(line, &value)) return value;
    }
  }
  ADD_FAILURE() << "no series " << series << " in:\n" << page;
  return -1;
}

std::string Jpeg() {
  cv::Mat img(240, 320, CV_8UC3);
  cv::randu(img, 0, 255);
  std::vector<uchar> buf;
  cv::imencode(".jpg", img, buf);
  return std::string(buf.begin(), buf.end());
}

class MetricsEndpointTest : public ::testing::Test {
 protected:
  void SetUp() override { StartServer({}); }

  // (Re)starts the server with `args` besides the metrics and log flags.
  void StartServer(std::vector<std::string> args) {
    args.push_back("--metrics_listen=127.0.0.1:0");
    args.push_back("--log_format=json");
    server_.reset();
    auto server = testing::ServerProcess::Start(args);
    ASSERT_TRUE(server.ok()) << server.status();
    server_ = *std::move(server);
    std::smatch match;
    const std::string log = server_->Log();
    ASSERT_TRUE(std::regex_search(
        log, match, std::regex("metrics on http://127.0.0.1:([0-9]+)/metrics")))
        << log;
    http_ = std::make_unique<httplib::Client>("127.0.0.1",
                                              std::stoi(match[1].str()));
    stub_ = v1::DiverLink::NewStub(grpc::CreateChannel(
        server_->address(), grpc::InsecureChannelCredentials()));
  }

  std::string Scrape() {
    auto response = http_->Get("/metrics");
    if (!response) {
      ADD_FAILURE() << "scrape failed: "
                    << httplib::to_string(response.error());
      return "";
    }
    EXPECT_EQ(response->status, 200);
    EXPECT_THAT(response->get_header_value("Content-Type"),
                HasSubstr("text/plain; version=0.0.4"));
    return response->body;
  }

  std::unique_ptr<testing::ServerProcess> server_;
  std::unique_ptr<httplib::Client> http_;
  std::unique_ptr<v1::DiverLink::Stub> stub_;
};

TEST_F(MetricsEndpointTest, CountsWhatAStreamDid) {
  const std::string idle = Scrape();
  EXPECT_EQ(Sample(idle, "diverlink_frames_received_total"), 0);
  EXPECT_EQ(Sample(idle, "diverlink_sessions{state=\"attached\"}"), 0);
  EXPECT_EQ(Sample(idle, "diverlink_frames_awaiting_analysis"), 0);
  EXPECT_EQ(
      Sample(idle, "diverlink_build_info{version=\"" DIVERLINK_VERSION "\"}"),
      1);

  v1::OpenSession open;
  open.set_session_id("counted");
  auto stream = client::SessionStream::Open(*stub_, open);
  ASSERT_TRUE(stream.ok()) << stream.status();

  // The six instructions as tokens, then three images and one that does
  // not decode, one frame at a time (so none is dropped).
  const std::vector<v1::Frame> script = client::ScriptFrames(
      client::SixTestInstructions(), client::ScriptOptions());
  int instructions = 0;
  int accepted = 0;
  for (const v1::Frame& frame : script) {
    auto result = (*stream)->Send(frame);
    ASSERT_TRUE(result.ok()) << result.status();
    ASSERT_EQ(result->status().code(), 0) << result->status().message();
    instructions += result->has_instruction();
    for (const v1::DecoderEvent& e : result->events()) {
      accepted += e.kind() == v1::DecoderEvent::TOKEN_ACCEPTED;
    }
  }
  ASSERT_EQ(instructions, 6);
  const std::string jpeg = Jpeg();
  uint64_t sequence = script.back().sequence();
  for (int i = 0; i < 4; ++i) {
    v1::Frame frame;
    frame.set_sequence(++sequence);
    frame.mutable_image()->set_encoding(v1::Image::JPEG);
    frame.mutable_image()->set_data(i < 3 ? jpeg : "not a jpeg");
    auto result = (*stream)->Send(frame);
    ASSERT_TRUE(result.ok()) << result.status();
    EXPECT_EQ(result->status().code() != 0, i == 3);
  }

  const std::string during = Scrape();
  const double frames = 4 + static_cast<double>(script.size());
  EXPECT_EQ(Sample(during, "diverlink_frames_received_total"), frames);
  EXPECT_EQ(Sample(during, "diverlink_frames_processed_total{status=\"ok\"}"),
            frames - 1);
  EXPECT_EQ(
      Sample(during, "diverlink_frames_processed_total{status=\"rejected\"}"),
      1);
  EXPECT_EQ(Sample(during, "diverlink_frames_dropped_total"), 0);
  EXPECT_EQ(Sample(during, "diverlink_instructions_total"), 6);
  EXPECT_EQ(Sample(during,
                   "diverlink_decoder_events_total{event=\"token_accepted\"}"),
            accepted);
  EXPECT_EQ(
      Sample(during,
             "diverlink_decoder_events_total{event=\"instruction_emitted\"}"),
      6);
  // Every processed frame went through the decoder; only the three images
  // through decoding and detection.
  EXPECT_EQ(
      Sample(during, "diverlink_stage_duration_seconds_count{stage=\"total\"}"),
      frames - 1);
  EXPECT_EQ(
      Sample(during,
             "diverlink_stage_duration_seconds_count{stage=\"image_decode\"}"),
      3);
  EXPECT_EQ(Sample(during,
                   "diverlink_stage_duration_seconds_bucket{stage=\"image_"
                   "decode\",le=\"+Inf\"}"),
            3);
  EXPECT_GT(Sample(during,
                   "diverlink_stage_duration_seconds_sum{stage=\"image_"
                   "decode\"}"),
            0);
  EXPECT_EQ(Sample(during, "diverlink_sessions{state=\"attached\"}"), 1);
  EXPECT_EQ(
      Sample(during, "diverlink_sessions_opened_total{resumed=\"false\"}"), 1);
  EXPECT_EQ(Sample(during, "diverlink_active_streams"), 1);
  EXPECT_GT(Sample(during, "process_resident_memory_bytes"), 1e6);

  ASSERT_TRUE((*stream)->Finish().ok());
  stream->reset();
  // The handler has ended once a resume finds the session detached.
  v1::OpenSession resume = open;
  auto again = client::SessionStream::Open(*stub_, resume);
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_TRUE((*again)->opened().resumed());
  ASSERT_TRUE((*again)->Finish().ok());
  again->reset();
  const std::string after = Scrape();
  EXPECT_EQ(Sample(after, "diverlink_sessions_opened_total{resumed=\"true\"}"),
            1);
  EXPECT_EQ(Sample(after, "diverlink_sessions{state=\"attached\"}") +
                Sample(after, "diverlink_sessions{state=\"detached\"}"),
            1);
}

// A robot that vanishes mid-burst leaves frames queued and drops no result
// reported: every frame taken off the wire is still accounted for, in the
// metrics and in the session's counters alike.
TEST_F(MetricsEndpointTest, FramesLeftQueuedWhenAStreamEndsCountAsDropped) {
  // A queue of 8, so that frames still wait when the server sees the robot
  // gone.
  const std::string config = testing::MakeTempDir() + "/diverlinkd.textproto";
  std::ofstream(config) << "frame_queue_size: 8\n";
  StartServer({"--config=" + config});
  v1::OpenSession open;
  open.set_session_id("vanished");
  auto stream = client::SessionStream::Open(*stub_, open, absl::Seconds(60));
  ASSERT_TRUE(stream.ok()) << stream.status();
  // A camera far faster than the CNNs, its results never read, gone while
  // frames still wait behind the one being analysed.
  const std::string jpeg = Jpeg();
  for (uint64_t sequence = 1; sequence <= 200; ++sequence) {
    v1::Frame frame;
    frame.set_sequence(sequence);
    frame.mutable_image()->set_encoding(v1::Image::JPEG);
    frame.mutable_image()->set_data(jpeg);
    ASSERT_TRUE((*stream)->Write(frame));
    absl::SleepFor(absl::Milliseconds(2));
  }
  (*stream)->Cancel();
  stream->reset();

  // Once the handler has ended (the session detached), nothing is in
  // flight.
  v1::Session session;
  for (int i = 0; i < 500; ++i) {
    grpc::ClientContext context;
    v1::GetSessionRequest request;
    request.set_name("sessions/vanished");
    ASSERT_TRUE(stub_->GetSession(&context, request, &session).ok());
    if (session.state() == v1::Session::DETACHED) break;
    absl::SleepFor(absl::Milliseconds(20));
  }
  ASSERT_EQ(session.state(), v1::Session::DETACHED);
  const std::string page = Scrape();
  const double received = Sample(page, "diverlink_frames_received_total");
  const double dropped = Sample(page, "diverlink_frames_dropped_total");
  const double processed =
      Sample(page, "diverlink_frames_processed_total{status=\"ok\"}") +
      Sample(page, "diverlink_frames_processed_total{status=\"rejected\"}");
  EXPECT_GT(received, 0);
  EXPECT_EQ(received, processed + dropped);
  EXPECT_EQ(session.stats().frames_received(), received);
  EXPECT_EQ(session.stats().frames_dropped(), dropped);
}

// Opening a session asks every other one whether it expired. That must not
// wait for a frame another robot's session is analysing (a 4096 x 4096
// image takes a quarter of a second to decode alone): here the open comes
// back while the frame is still in flight, so no frame is processed yet.
// (The counters are lock-free: a scrape waits on no session.)
TEST_F(MetricsEndpointTest, AnOpenDoesNotWaitForAnotherSessionsFrame) {
  v1::OpenSession busy;
  busy.set_session_id("busy");
  auto stream = client::SessionStream::Open(*stub_, busy, absl::Seconds(60));
  ASSERT_TRUE(stream.ok()) << stream.status();
  cv::Mat big(4096, 4096, CV_8UC3, cv::Scalar(90, 120, 60));
  std::vector<uchar> png;
  cv::imencode(".png", big, png, {cv::IMWRITE_PNG_COMPRESSION, 9});
  for (uint64_t sequence = 1; sequence <= 2; ++sequence) {
    v1::Frame frame;
    frame.set_sequence(sequence);
    frame.mutable_image()->set_encoding(v1::Image::PNG);
    frame.mutable_image()->set_data(png.data(), png.size());
    ASSERT_TRUE((*stream)->Write(frame));
  }
  absl::SleepFor(absl::Milliseconds(50));  // The first is being decoded.

  // Without pipelines of its own to build, so that the open is quick in
  // every build.
  v1::OpenSession other;
  other.set_session_id("newcomer");
  other.mutable_pipelines()->set_diver_detector(v1::DIVER_DETECTOR_NONE);
  other.mutable_pipelines()->set_gesture_recognizer(
      v1::GESTURE_RECOGNIZER_NONE);
  auto opened = client::SessionStream::Open(*stub_, other, absl::Seconds(60));
  ASSERT_TRUE(opened.ok()) << opened.status();
  const std::string page = Scrape();
  EXPECT_EQ(Sample(page, "diverlink_frames_received_total"), 2);
  EXPECT_EQ(Sample(page, "diverlink_frames_processed_total{status=\"ok\"}"), 0)
      << "the open waited for the busy session's frame";

  // Frame 2 is answered; frame 1 too, unless it was still waiting when
  // frame 2 came (then dropped for it).
  v1::FrameResult result;
  do {
    ASSERT_TRUE((*stream)->Read(result)) << (*stream)->Finish();
    EXPECT_EQ(result.status().code(), 0) << result.status().message();
    EXPECT_EQ(result.image_width(), 4096u);
  } while (result.sequence() < 2);
  EXPECT_TRUE((*stream)->Finish().ok());
  EXPECT_TRUE((*opened)->Finish().ok());
}

TEST_F(MetricsEndpointTest, OnlyMetricsIsServed) {
  auto response = http_->Get("/");
  ASSERT_TRUE(response);
  EXPECT_EQ(response->status, 404);
}

TEST_F(MetricsEndpointTest, LogLinesAreJsonObjects) {
  const std::string log = server_->Log();
  const std::regex line(
      R"re(\{"time":"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{3}Z","level":"(info|warning|error)","message":"([^"\\]|\\.)*"\})re");
  int lines = 0;
  for (absl::string_view l : absl::StrSplit(log, '\n', absl::SkipEmpty())) {
    EXPECT_TRUE(std::regex_match(std::string(l), line)) << l;
    ++lines;
  }
  EXPECT_GE(lines, 2);  // Listening, metrics.
}

TEST(MetricsSettingsTest, BadSettingsStopTheServerWithTheirName) {
  struct Case {
    std::vector<std::string> args;
    const char* error;
  };
  // A port that is taken: the gRPC port of a running server.
  auto running = testing::ServerProcess::Start({});
  ASSERT_TRUE(running.ok()) << running.status();
  const std::vector<Case> cases = {
      {{"--metrics_listen=9464"}, "metrics_listen: \"9464\" is not host:port"},
      {{"--metrics_listen=unix:/tmp/m.sock"}, "is not host:port"},
      {{"--metrics_listen=127.0.0.1:http"}, "expected host:port"},
      {{"--metrics_listen=" + (*running)->address()}, "cannot bind"},
      {{"--log_format=xml"}, "log_format: \"xml\" is neither"},
  };
  for (const Case& c : cases) {
    std::vector<std::string> args = c.args;
    args.push_back("--listen=127.0.0.1:0");
    const testing::ExitResult exit =
        testing::RunDiverlinkdToExit(args, absl::Seconds(30));
    EXPECT_NE(exit.exit_code, 0) << c.args[0];
    EXPECT_THAT(exit.log, HasSubstr(c.error)) << c.args[0];
    EXPECT_THAT(exit.log, Not(HasSubstr("listening on"))) << c.args[0];
  }
}

}  // namespace
}  // namespace diverlink::server
