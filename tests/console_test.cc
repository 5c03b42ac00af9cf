// SPDX-License-Identifier: Apache-2.0
//
// diverlink-console against a real diverlinkd: it watches a session while
// a robot streams a signed instruction, prints one JSON object per result
// (or a line per result when not on a terminal), lists sessions, and
// changes a session's hold threshold and resets its decoder, records an
// annotated video of a sim session while its live view runs in tmux; bad
// requests end with a clear error.

#include <unistd.h>

#include <cstdio>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/time/clock.h"
#include "client/scripted_session.h"
#include "client/session_stream.h"
#include "gmock/gmock.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "opencv2/imgcodecs.hpp"
#include "opencv2/videoio.hpp"
#include "sim/renderer.h"
#include "sim/simulation.h"
#include "tests/server_process.h"

namespace diverlink {
namespace {

using ::testing::HasSubstr;

const std::string kConsole =
    std::string(DIVERLINK_BINARY_DIR) + "/client/console/diverlink-console";

class ConsoleTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto server = testing::ServerProcess::Start({});
    ASSERT_TRUE(server.ok()) << server.status();
    server_ = std::move(*server);
    stub_ = v1::DiverLink::NewStub(grpc::CreateChannel(
        server_->address(), grpc::InsecureChannelCredentials()));
  }

  testing::ExitResult Console(std::vector<std::string> args) {
    args.insert(args.begin(), "--server=" + server_->address());
    return testing::RunToExit(kConsole, args, absl::Seconds(60));
  }

  v1::Session Get(const std::string& id) {
    grpc::ClientContext context;
    v1::GetSessionRequest request;
    request.set_name("sessions/" + id);
    v1::Session session;
    EXPECT_TRUE(stub_->GetSession(&context, request, &session).ok());
    return session;
  }

  // Streams the first test instruction (STOP HOVER 50s GO) once a watcher
  // is attached; returns the frames sent.
  int StreamOnceWatched(client::SessionStream& stream, const std::string& id) {
    for (int i = 0; i < 500 && Get(id).watcher_count() == 0; ++i) {
      absl::SleepFor(absl::Milliseconds(10));
    }
    EXPECT_EQ(Get(id).watcher_count(), 1u);
    const std::vector<v1::Frame> frames = client::ScriptFrames(
        {client::SixTestInstructions()[0]}, client::ScriptOptions{});
    for (const v1::Frame& f : frames) EXPECT_TRUE(stream.Send(f).ok());
    return static_cast<int>(frames.size());
  }

  void Close(const std::string& id) {
    grpc::ClientContext context;
    v1::CloseSessionRequest request;
    request.set_name("sessions/" + id);
    google::protobuf::Empty empty;
    EXPECT_TRUE(stub_->CloseSession(&context, request, &empty).ok());
  }

  std::unique_ptr<testing::ServerProcess> server_;
  std::unique_ptr<v1::DiverLink::Stub> stub_;
};

TEST_F(ConsoleTest, WatchPrintsOneJsonObjectPerResultUntilTheSessionCloses) {
  v1::OpenSession open;
  open.set_session_id("console-json");
  open.mutable_robot()->set_robot_id("aqua-7");
  auto stream = client::SessionStream::Open(*stub_, open);
  ASSERT_TRUE(stream.ok()) << stream.status();
  testing::ExitResult watch{};
  std::thread console([&] {
    watch = Console({"watch", "console-json", "--json"});
  });
  const int sent = StreamOnceWatched(**stream, "console-json");
  ASSERT_TRUE((*stream)->Finish().ok());
  Close("console-json");
  console.join();
  ASSERT_EQ(watch.exit_code, 0) << watch.log;
  const std::vector<std::string> lines =
      absl::StrSplit(watch.log, '\n', absl::SkipEmpty());
  ASSERT_EQ(static_cast<int>(lines.size()), sent) << watch.log;
  int instructions = 0;
  for (const std::string& line : lines) {
    EXPECT_EQ(line.front(), '{') << line;
    EXPECT_EQ(line.back(), '}') << line;
    if (line.find("\"text\":\"STOP HOVER 50s GO\"") != std::string::npos) {
      ++instructions;
    }
  }
  EXPECT_EQ(instructions, 1);
}

TEST_F(ConsoleTest, WatchWithoutATerminalPrintsALinePerResult) {
  v1::OpenSession open;
  open.set_session_id("console-lines");
  auto stream = client::SessionStream::Open(*stub_, open);
  ASSERT_TRUE(stream.ok()) << stream.status();
  testing::ExitResult watch{};
  std::thread console([&] { watch = Console({"watch", "console-lines"}); });
  const int sent = StreamOnceWatched(**stream, "console-lines");
  ASSERT_TRUE((*stream)->Finish().ok());
  Close("console-lines");
  console.join();
  ASSERT_EQ(watch.exit_code, 0) << watch.log;
  const std::vector<std::string> lines =
      absl::StrSplit(watch.log, '\n', absl::SkipEmpty());
  EXPECT_EQ(static_cast<int>(lines.size()), sent);
  EXPECT_THAT(watch.log, HasSubstr("console-lines frame 1 |"));
  EXPECT_THAT(watch.log, HasSubstr("| INSTRUCTION STOP HOVER 50s GO"));
  EXPECT_THAT(watch.log, HasSubstr("holding HOVER"));
}

// Runs `command` in a shell and returns what it printed.
std::string Output(const std::string& command) {
  std::string out;
  if (FILE* pipe = popen(command.c_str(), "r")) {
    char buffer[4096];
    for (size_t n; (n = fread(buffer, 1, sizeof(buffer), pipe)) > 0;) {
      out.append(buffer, n);
    }
    pclose(pipe);
  }
  return out;
}

TEST_F(ConsoleTest, TheLiveViewFitsAnEightyByTwentyFourTerminal) {
  ASSERT_EQ(std::system("tmux -V > /dev/null 2>&1"), 0)
      << "tmux is needed (deploy/bootstrap.sh installs it)";
  v1::OpenSession open;
  open.set_session_id("console-tmux");
  open.mutable_robot()->set_robot_id("aqua-5");
  auto stream = client::SessionStream::Open(*stub_, open);
  ASSERT_TRUE(stream.ok()) << stream.status();
  // A tmux server of the test's own, so no user's sessions are touched.
  const std::string tmux = absl::StrCat("tmux -L diverlink-test-", getpid());
  ASSERT_EQ(
      std::system(absl::StrCat(tmux, " new-session -d -s console -x 80 -y 24 '",
                               kConsole, " --server=", server_->address(),
                               " watch console-tmux'")
                      .c_str()),
      0);
  StreamOnceWatched(**stream, "console-tmux");
  absl::SleepFor(absl::Milliseconds(300));  // The last redraw.
  const std::string screen = Output(tmux + " capture-pane -p -t console");
  std::system((tmux + " kill-server").c_str());
  const std::vector<std::string> lines = absl::StrSplit(screen, '\n');
  EXPECT_LE(lines.size(), 25u);  // 24 rows and the final newline.
  for (const std::string& line : lines) EXPECT_LE(line.size(), 80u) << line;
  EXPECT_THAT(screen, HasSubstr("console-tmux  robot aqua-5  attached"));
  EXPECT_THAT(screen, HasSubstr("decoder  "));
  EXPECT_THAT(screen, HasSubstr("holding  "));
  EXPECT_THAT(screen, HasSubstr("STOP HOVER 50s GO"));
  EXPECT_TRUE((*stream)->Finish().ok());
}

// A diver signing in the sim, streamed as JPEG through the default
// session while the console watches in a tmux pane with --record: the live
// view shows the diver, the hands and the decoder, and the video has one
// annotated preview per 200 ms of capture time at 640x480.
TEST_F(ConsoleTest, ASimSessionIsWatchedLiveAndRecordedAsAnAnnotatedVideo) {
  ASSERT_EQ(std::system("tmux -V > /dev/null 2>&1"), 0)
      << "tmux is needed (deploy/bootstrap.sh installs it)";
  auto scenario = sim::Simulation::LoadScenario(
      DIVERLINK_SOURCE_DIR "/config/scenarios/signer-stop-hover.textproto");
  ASSERT_TRUE(scenario.ok()) << scenario.status();
  auto simulation = sim::Simulation::Create(*scenario);
  ASSERT_TRUE(simulation.ok()) << simulation.status();
  sim::Renderer renderer(simulation->intrinsics(), simulation->environment());

  v1::OpenSession open;
  open.set_session_id("console-sim");
  open.mutable_robot()->set_robot_id("aqua-sim");
  auto stream = client::SessionStream::Open(*stub_, open, absl::Seconds(120));
  ASSERT_TRUE(stream.ok()) << stream.status();
  const std::string video = testing::MakeTempDir() + "/console-sim.avi";
  const std::string tmux = absl::StrCat("tmux -L diverlink-sim-", getpid());
  ASSERT_EQ(
      std::system(absl::StrCat(tmux, " new-session -d -s console -x 80 -y 24 '",
                               kConsole, " --server=", server_->address(),
                               " watch console-sim --record=", video,
                               " --preview_side=320 --preview_fps=5'")
                      .c_str()),
      0);
  for (int i = 0; i < 500 && Get("console-sim").watcher_count() == 0; ++i) {
    absl::SleepFor(absl::Milliseconds(10));
  }
  ASSERT_EQ(Get("console-sim").watcher_count(), 1u);

  std::string screen;
  for (int f = 0; f < simulation->frames(); ++f) {
    v1::Frame frame;
    frame.set_sequence(static_cast<uint64_t>(f) + 1);
    frame.mutable_capture_time()->set_seconds(1'800'000'000 + f / 10);
    frame.mutable_capture_time()->set_nanos((f % 10) * 100'000'000);
    std::vector<uchar> jpeg;
    ASSERT_TRUE(cv::imencode(
        ".jpg", renderer.Render(simulation->At(f), f, nullptr), jpeg));
    frame.mutable_image()->set_encoding(v1::Image::JPEG);
    frame.mutable_image()->set_data(jpeg.data(), jpeg.size());
    auto r = (*stream)->Send(frame);
    ASSERT_TRUE(r.ok()) << r.status();
    ASSERT_EQ(r->status().code(), 0) << r->status().message();
    // Mid-instruction, while the diver's hands are up.
    if (f == 40) {
      absl::SleepFor(absl::Milliseconds(300));  // The last redraw.
      screen = Output(tmux + " capture-pane -p -t console");
    }
  }
  ASSERT_TRUE((*stream)->Finish().ok());
  Close("console-sim");
  // The console ends with the session, and its pane with it.
  for (int i = 0; i < 100; ++i) {
    if (std::system((tmux + " has-session -t console 2>/dev/null").c_str()) !=
        0)
      break;
    absl::SleepFor(absl::Milliseconds(100));
  }
  std::system((tmux + " kill-server 2>/dev/null").c_str());

  EXPECT_THAT(screen, HasSubstr("console-sim  robot aqua-sim  attached"));
  EXPECT_THAT(screen, HasSubstr("diver    track "));
  EXPECT_THAT(screen, HasSubstr("hands    "));
  EXPECT_THAT(screen, HasSubstr("decoder  "));
  EXPECT_THAT(screen, HasSubstr("holding  "));
  for (absl::string_view line : absl::StrSplit(screen, '\n')) {
    EXPECT_LE(line.size(), 80u) << line;
  }

  cv::VideoCapture recorded(video);
  ASSERT_TRUE(recorded.isOpened()) << video;
  int frames = 0;
  cv::Mat frame;
  while (recorded.read(frame)) {
    ++frames;
    EXPECT_EQ(frame.cols, 640);
    EXPECT_EQ(frame.rows, 480);
  }
  EXPECT_EQ(frames, simulation->frames() / 2);
}

TEST_F(ConsoleTest, ListsChangesTheHoldResetsAndClosesSessions) {
  v1::OpenSession open;
  open.set_session_id("console-ops");
  open.mutable_robot()->set_robot_id("aqua-9");
  auto stream = client::SessionStream::Open(*stub_, open);
  ASSERT_TRUE(stream.ok()) << stream.status();
  // STOP accepted, the instruction half-signed.
  const std::vector<v1::Frame> frames = client::ScriptFrames(
      {client::SixTestInstructions()[0]}, client::ScriptOptions{});
  for (size_t i = 0; i < 16; ++i) ASSERT_TRUE((*stream)->Send(frames[i]).ok());
  ASSERT_EQ(Get("console-ops").decoder().accepted_tokens_size(), 1);

  const testing::ExitResult list = Console({"list"});
  ASSERT_EQ(list.exit_code, 0) << list.log;
  EXPECT_THAT(list.log, HasSubstr("console-ops"));
  EXPECT_THAT(list.log, HasSubstr("aqua-9"));
  EXPECT_THAT(list.log, HasSubstr("ATTACHED"));

  const testing::ExitResult hold = Console({"set-hold", "console-ops", "3"});
  ASSERT_EQ(hold.exit_code, 0) << hold.log;
  EXPECT_EQ(Get("console-ops").decoder_config().hold_frames(), 3u);

  const testing::ExitResult reset = Console({"reset", "console-ops"});
  ASSERT_EQ(reset.exit_code, 0) << reset.log;
  EXPECT_EQ(Get("console-ops").decoder().accepted_tokens_size(), 0);

  const testing::ExitResult close = Console({"close", "console-ops"});
  ASSERT_EQ(close.exit_code, 0) << close.log;
  grpc::ClientContext context;
  v1::GetSessionRequest request;
  request.set_name("sessions/console-ops");
  v1::Session gone;
  EXPECT_EQ(stub_->GetSession(&context, request, &gone).error_code(),
            grpc::StatusCode::NOT_FOUND);
  EXPECT_FALSE((*stream)->Finish().ok());  // The server ended the stream.
}

TEST_F(ConsoleTest, BadRequestsEndWithAClearErrorAndChangeNothing) {
  v1::OpenSession open;
  open.set_session_id("console-bad");
  auto stream = client::SessionStream::Open(*stub_, open);
  ASSERT_TRUE(stream.ok()) << stream.status();
  const uint32_t hold = Get("console-bad").decoder_config().hold_frames();

  const testing::ExitResult zero = Console({"set-hold", "console-bad", "0"});
  EXPECT_EQ(zero.exit_code, 1);
  EXPECT_THAT(zero.log, HasSubstr("at least 1"));
  EXPECT_EQ(Get("console-bad").decoder_config().hold_frames(), hold);

  const testing::ExitResult missing = Console({"watch", "no-such-robot"});
  EXPECT_EQ(missing.exit_code, 1);
  EXPECT_THAT(missing.log, HasSubstr("NOT_FOUND"));

  const testing::ExitResult unwritable =
      Console({"watch", "console-bad", "--record=/nonexistent-dir/watch.avi"});
  EXPECT_EQ(unwritable.exit_code, 1);
  EXPECT_THAT(unwritable.log, HasSubstr("record file"));
  EXPECT_EQ(Get("console-bad").watcher_count(), 0u);

  const testing::ExitResult usage = Console({"dance"});
  EXPECT_EQ(usage.exit_code, 1);
  EXPECT_THAT(usage.log, HasSubstr("usage: diverlink-console"));
  EXPECT_TRUE((*stream)->Finish().ok());
}

}  // namespace
}  // namespace diverlink
