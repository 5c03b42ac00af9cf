// SPDX-License-Identifier: Apache-2.0
//
// diverlink-pilot as a robot runs it: the real binary plays a folder of
// rendered frames in real time through a real diverlinkd and sends its
// commands as UDP JSON to a listener on loopback. Checks the commands come
// in sequence and in time order, that the robot is left hovering when the
// camera ends, that a dry run without a robot answers every frame, and that
// bad settings stop it before anything moves, naming the problem.

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <fstream>
#include <iterator>
#include <regex>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "opencv2/imgcodecs.hpp"
#include "sim/renderer.h"
#include "sim/simulation.h"
#include "tests/server_process.h"
#include "tests/slowdown.h"

namespace diverlink {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

const std::string kPilot =
    std::string(DIVERLINK_BINARY_DIR) + "/client/pilot/diverlink-pilot";

// A value of the one-line JSON object the UDP link sends ("key":value).
double Field(const std::string& json, const std::string& key) {
  const size_t at = json.find("\"" + key + "\":");
  if (at == std::string::npos) return std::nan("");
  const size_t start = at + key.size() + 3;
  const size_t end = json.find_first_of(",}", start);
  double v = std::nan("");
  if (!absl::SimpleAtod(json.substr(start, end - start), &v)) {
    return std::nan("");
  }
  return v;
}

// A folder of `count` rendered frames of a pool swimmer at 10 fps.
std::string RenderedFolder(int count) {
  auto scenario = sim::Simulation::LoadScenario(
      DIVERLINK_SOURCE_DIR "/config/scenarios/pool-swimmer.textproto");
  EXPECT_TRUE(scenario.ok()) << scenario.status();
  auto simulation = sim::Simulation::Create(*scenario);
  EXPECT_TRUE(simulation.ok());
  if (!simulation.ok()) return "";
  sim::Renderer renderer(simulation->intrinsics(), simulation->environment());
  const std::string frames = testing::MakeTempDir();
  for (int i = 0; i < count; ++i) {
    EXPECT_TRUE(cv::imwrite(absl::StrCat(frames, "/", i, ".jpg"),
                            renderer.Render(simulation->At(i), i, nullptr)));
  }
  return frames;
}

// Whether a command moves the robot (roll is the autopilot's).
bool Moving(const std::string& command) {
  for (const char* control : {"pitch", "yaw", "heave", "speed"}) {
    if (Field(command, control) != 0.0) return true;
  }
  return false;
}

// How often `needle` occurs in `text`.
int Count(const std::string& text, const std::string& needle) {
  int n = 0;
  for (size_t at = 0; (at = text.find(needle, at)) != std::string::npos; ++at)
    ++n;
  return n;
}

std::string ReadAll(const std::string& path) {
  std::ifstream in(path);
  return std::string((std::istreambuf_iterator<char>(in)),
                     std::istreambuf_iterator<char>());
}

// The robot's end of the UDP link: every command the pilot sent, in order.
class UdpRobot {
 public:
  // On `port` (0: any free one).
  explicit UdpRobot(int port = 0) : sock_(socket(AF_INET, SOCK_DGRAM, 0)) {
    sockaddr_in addr{};
    addr.sin_family = AF_INET;
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    addr.sin_port = htons(static_cast<uint16_t>(port));
    socklen_t len = sizeof(addr);
    ok_ = sock_ >= 0 &&
          bind(sock_, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) == 0 &&
          getsockname(sock_, reinterpret_cast<sockaddr*>(&addr), &len) == 0;
    port_ = ntohs(addr.sin_port);
    timeval wait{0, 100000};
    setsockopt(sock_, SOL_SOCKET, SO_RCVTIMEO, &wait, sizeof(wait));
  }
  ~UdpRobot() { close(sock_); }

  bool ok() const { return ok_; }
  int port() const { return port_; }
  std::string LinkFlag() const {
    return absl::StrCat("--link=udp:127.0.0.1:", port_);
  }
  // Waits up to 100 ms for one command; false when none came.
  bool Receive() {
    char buffer[512];
    const ssize_t n = recv(sock_, buffer, sizeof(buffer), 0);
    if (n > 0) commands.emplace_back(buffer, static_cast<size_t>(n));
    return n > 0;
  }

  std::vector<std::string> commands;

 private:
  const int sock_;
  bool ok_ = false;
  int port_ = 0;
};

// The pilot's flag for a config whose folder cameras play at 10 frames/s,
// slowed down as much as this build is (tests/slowdown.h): footage played
// in real time must leave the server the time it needs per frame.
std::string CameraRate() {
  const std::string path = testing::MakeTempDir() + "/camera.textproto";
  std::ofstream(path) << "camera { fps: " << 10.0 / testing::kSlowdown
                      << " }\n";
  return "--config=" + path;
}

// diverlink-pilot with `args`, on a thread of its own until it exits.
class PilotRun {
 public:
  explicit PilotRun(std::vector<std::string> args)
      : thread_([this, args] {
          exit_ = testing::RunToExit(kPilot, args,
                                     absl::Seconds(120) * testing::kSlowdown);
          done_ = true;
        }) {}
  ~PilotRun() { Join(); }
  bool done() const { return done_.load(); }
  const testing::ExitResult& Join() {
    if (thread_.joinable()) thread_.join();
    return exit_;
  }

 private:
  std::atomic<bool> done_{false};
  testing::ExitResult exit_{};
  std::thread thread_;
};

TEST(PilotLiveTest, PlaysAFolderAndCommandsAtTheControlRate) {
  // 2.5 s of camera.
  const std::string frames = RenderedFolder(25);
  ASSERT_FALSE(frames.empty());
  UdpRobot robot;
  ASSERT_TRUE(robot.ok());
  auto server = testing::ServerProcess::Start({});
  ASSERT_TRUE(server.ok()) << server.status();
  const std::string log = testing::MakeTempDir() + "/pilot.jsonl";
  PilotRun pilot({"--server=" + (*server)->address(), "--camera=dir:" + frames,
                  robot.LinkFlag(), "--session_id=live-test", "--log=" + log,
                  "--quiet", CameraRate()});
  while (!pilot.done()) robot.Receive();
  const testing::ExitResult& exit = pilot.Join();
  while (robot.Receive()) {  // The last commands may still be queued.
  }
  ASSERT_EQ(exit.exit_code, 0) << exit.log;

  // Commands while the frames played, then the closing hover, in sequence
  // from 1 and in time order. (How many per second is wall-clock timing,
  // which no test asserts; the closed-loop test checks the 20 Hz ticks in
  // sim time.)
  const std::vector<std::string>& commands = robot.commands;
  ASSERT_GE(commands.size(), 2u) << exit.log;
  for (size_t i = 0; i < commands.size(); ++i) {
    EXPECT_EQ(Field(commands[i], "sequence"), static_cast<double>(i + 1))
        << commands[i];
    if (i > 0) {
      EXPECT_GE(Field(commands[i], "timestamp"),
                Field(commands[i - 1], "timestamp"));
    }
  }
  // Left hovering.
  for (const char* control : {"roll", "pitch", "yaw", "heave", "speed"}) {
    EXPECT_EQ(Field(commands.back(), control), 0.0) << commands.back();
  }
  const std::string text = ReadAll(log);
  EXPECT_THAT(text, HasSubstr("\"event\":\"session_opened\""));
  EXPECT_THAT(text, HasSubstr("\"task\":\"FOLLOW\""));
  EXPECT_EQ((*server)->Stop(), 0) << (*server)->Log();
}

// A robot bridge that is not listening yet: the kernel refuses every
// other datagram (reporting the ICMP refusal on the send after it), which
// was logged at 10 Hz. It is one outage, said once, and its end is said
// once the bridge takes commands.
TEST(PilotLiveTest, ARobotBridgeThatIsNotListeningYetIsSaidOnce) {
  const std::string frames = RenderedFolder(50);  // 5 s of camera.
  ASSERT_FALSE(frames.empty());
  int port = 0;
  {
    UdpRobot gone;  // Takes a free port and gives it back.
    ASSERT_TRUE(gone.ok());
    port = gone.port();
  }
  auto server = testing::ServerProcess::Start({});
  ASSERT_TRUE(server.ok()) << server.status();
  const std::string log = testing::MakeTempDir() + "/pilot.jsonl";
  PilotRun pilot({"--server=" + (*server)->address(), "--camera=dir:" + frames,
                  absl::StrCat("--link=udp:127.0.0.1:", port),
                  "--session_id=late-bridge", "--log=" + log, "--quiet",
                  CameraRate()});
  // The bridge comes up once the pilot has failed to reach it.
  while (!pilot.done() && Count(ReadAll(log), "link_error") == 0) {
    absl::SleepFor(absl::Milliseconds(20));
  }
  UdpRobot robot(port);
  ASSERT_TRUE(robot.ok());
  while (!pilot.done()) robot.Receive();
  const testing::ExitResult& exit = pilot.Join();
  ASSERT_EQ(exit.exit_code, 0) << exit.log;
  const std::string text = ReadAll(log);
  EXPECT_EQ(Count(text, "\"event\":\"link_error\""), 1) << text;
  EXPECT_THAT(text, HasSubstr("Connection refused"));
  EXPECT_EQ(Count(text, "\"event\":\"link_recovered\""), 1) << text;
  EXPECT_FALSE(robot.commands.empty());
  EXPECT_EQ((*server)->Stop(), 0) << (*server)->Log();
}

// Footage without a robot (the demo on a user's own video): every frame is
// streamed and answered, or skipped and counted as such, and the closing
// line says what the server saw. (A frame is skipped when the pilot is
// behind the footage's clock, e.g. on the first, while the server warms
// up: how often is wall-clock timing, which no test asserts.)
TEST(PilotLiveTest, ADryRunOnFootageAccountsForEveryFrameAndSaysWhatItSaw) {
  const std::string frames = RenderedFolder(12);
  ASSERT_FALSE(frames.empty());
  auto server = testing::ServerProcess::Start({});
  ASSERT_TRUE(server.ok()) << server.status();
  const std::string log = testing::MakeTempDir() + "/pilot.jsonl";
  const testing::ExitResult exit = testing::RunToExit(
      kPilot,
      {"--server=" + (*server)->address(), "--camera=dir:" + frames,
       "--link=none", "--session_id=dry-run", "--log=" + log, "--quiet",
       CameraRate()},
      absl::Seconds(60) * testing::kSlowdown);
  ASSERT_EQ(exit.exit_code, 0) << exit.log;
  std::smatch summary;
  ASSERT_TRUE(std::regex_search(
      exit.log, summary,
      std::regex(R"((\d+) frames streamed \((\d+) skipped while behind\), )"
                 R"((\d+) results, diver seen in )")))
      << exit.log;
  const int streamed = std::stoi(summary[1]);
  const int skipped = std::stoi(summary[2]);
  const int results = std::stoi(summary[3]);
  EXPECT_EQ(streamed + skipped, 12) << exit.log;
  EXPECT_GE(streamed, 1) << exit.log;
  EXPECT_EQ(results, streamed) << exit.log;
  EXPECT_THAT(exit.log, HasSubstr("instructions []"));
  EXPECT_EQ((*server)->Stop(), 0) << (*server)->Log();
}

// The server dies (SIGKILL) under a following robot and comes back on the
// same port: the robot is sent to hover while the server is gone, the pilot
// reconnects by itself, and carries on with a fresh session (a restarted
// server remembers no session: docs/reliability.md).
TEST(PilotLiveTest, AKilledServerMeansHoverThenTheRobotReconnectsByItself) {
  const std::string frames = RenderedFolder(100);  // 10 s of camera.
  ASSERT_FALSE(frames.empty());
  UdpRobot robot;
  ASSERT_TRUE(robot.ok());
  auto server = testing::ServerProcess::Start({});
  ASSERT_TRUE(server.ok()) << server.status();
  const std::string address = (*server)->address();
  const std::string log = testing::MakeTempDir() + "/pilot.jsonl";
  PilotRun pilot({"--server=" + address, "--camera=dir:" + frames,
                  robot.LinkFlag(), "--session_id=fault-test", "--log=" + log,
                  "--quiet", CameraRate()});
  const std::vector<std::string>& commands = robot.commands;
  // Following: wait for a command that moves the robot.
  while (!pilot.done() && (commands.empty() || !Moving(commands.back()))) {
    robot.Receive();
  }
  ASSERT_FALSE(pilot.done()) << "the robot never moved: " << pilot.Join().log;
  const size_t at_kill = commands.size();
  (*server)->Kill();
  const absl::Time killed = absl::Now();
  // Two seconds without a server.
  while (absl::Now() - killed < absl::Seconds(2)) robot.Receive();
  const size_t at_restart = commands.size();
  auto restarted = testing::ServerProcess::Start({"--listen=" + address});
  ASSERT_TRUE(restarted.ok()) << restarted.status();
  while (!pilot.done()) robot.Receive();
  const testing::ExitResult& exit = pilot.Join();
  ASSERT_EQ(exit.exit_code, 0) << exit.log;

  // While the server was gone the robot was brought to hover and kept
  // there (the commands kept coming, at the control rate).
  ASSERT_GT(at_restart, at_kill + 10);
  size_t first_hover = at_kill;
  while (first_hover < at_restart && Moving(commands[first_hover]))
    ++first_hover;
  ASSERT_LT(first_hover, at_restart);
  for (size_t i = first_hover; i < at_restart; ++i)
    EXPECT_FALSE(Moving(commands[i])) << i << ": " << commands[i];
  std::printf("hover %.0f ms after the kill (command %zu of %zu)\n",
              1000 * (Field(commands[first_hover], "timestamp") -
                      absl::ToUnixMicros(killed) / 1e6),
              first_hover - at_kill, at_restart - at_kill);
  // Reconnected by itself, to a server that starts the session afresh.
  const std::string text = ReadAll(log);
  EXPECT_THAT(text, HasSubstr("\"event\":\"link_dropped\""));
  EXPECT_EQ(Count(text, "\"event\":\"session_opened\""), 2) << text;
  EXPECT_THAT(text, HasSubstr("\"resumed\":false"));
  EXPECT_EQ((*restarted)->Stop(), 0) << (*restarted)->Log();
}

// The issue's bad link between pilot and server, made by diverlink-impair:
// 100 +- 30 ms each way, 2 Mbit/s, and every connection cut every 8 s
// (tools/impair_proxy.cc; scripts/impaired-link.sh runs the 30 s version).
// The stream keeps working across the cuts by resuming its session, the
// camera's frames are skipped rather than queued when the link is slower
// than the camera, and the robot hovers while the link is down.
TEST(PilotLiveTest, ABadLinkWithCutsKeepsStreamingAndHoversWhileDown) {
  const std::string frames = RenderedFolder(200);  // 20 s of camera.
  ASSERT_FALSE(frames.empty());
  UdpRobot robot;
  ASSERT_TRUE(robot.ok());
  auto server = testing::ServerProcess::Start({});
  ASSERT_TRUE(server.ok()) << server.status();
  auto proxy = testing::ServerProcess::StartProgram(
      std::string(DIVERLINK_BINARY_DIR) + "/tests/diverlink-impair",
      {"--target=" + (*server)->address(), "--latency_ms=100", "--jitter_ms=30",
       "--rate_kbit=2000", "--cut_every_s=8"});
  ASSERT_TRUE(proxy.ok()) << proxy.status();
  const std::string log = testing::MakeTempDir() + "/pilot.jsonl";
  // At the camera's own 10 frames/s whatever the build: the point is a
  // camera faster than the link.
  PilotRun pilot({"--server=" + (*proxy)->address(), "--camera=dir:" + frames,
                  robot.LinkFlag(), "--session_id=bad-link", "--log=" + log});
  while (!pilot.done()) robot.Receive();
  const testing::ExitResult& exit = pilot.Join();
  ASSERT_EQ(exit.exit_code, 0) << exit.log;
  const size_t summary =
      exit.log.rfind("\n", exit.log.rfind("frames streamed"));
  ASSERT_NE(summary, std::string::npos) << exit.log;
  std::printf("%s", exit.log.substr(summary + 1).c_str());

  const std::string text = ReadAll(log);
  const int drops = Count(text, "\"event\":\"link_dropped\"");
  EXPECT_GE(drops, 2) << text;
  // Each cut is followed by a resume of the same session, its decoder kept.
  EXPECT_EQ(Count(text, "\"resumed\":true"), drops) << text;
  // Frames that came while the link was busy were skipped, not queued.
  EXPECT_THAT(exit.log, Not(HasSubstr("(0 skipped while behind)")));
  // Hover while the link was down, and following again after.
  const std::vector<std::string>& commands = robot.commands;
  int moving_then_hover = 0;
  for (size_t i = 1; i < commands.size(); ++i)
    moving_then_hover += Moving(commands[i - 1]) && !Moving(commands[i]);
  EXPECT_GE(moving_then_hover, drops) << "hovered less often than the link "
                                         "dropped";
  EXPECT_FALSE(Moving(commands.back()));
  (*proxy)->Kill();
  EXPECT_EQ((*server)->Stop(), 0) << (*server)->Log();
}

TEST(PilotLiveTest, BadSettingsStopItBeforeAnythingMovesNamingTheProblem) {
  const std::string dir = testing::MakeTempDir();
  std::ofstream(dir + "/pilot.textproto") << "servo { yaw { kp: -1 } }\n";
  auto bad_gain = testing::RunToExit(
      kPilot, {"--config=" + dir + "/pilot.textproto"}, absl::Seconds(20));
  EXPECT_EQ(bad_gain.exit_code, 1);
  EXPECT_THAT(bad_gain.log, HasSubstr("servo.yaw"));
  EXPECT_THAT(bad_gain.log, HasSubstr("kp"));

  auto no_camera = testing::RunToExit(
      kPilot, {"--camera=dir:" + dir + "/none", "--link=udp:127.0.0.1:9"},
      absl::Seconds(20));
  EXPECT_EQ(no_camera.exit_code, 1);
  EXPECT_THAT(no_camera.log, HasSubstr(dir + "/none"));

  auto bad_link = testing::RunToExit(kPilot, {"--link=serial:/dev/ttyS0"},
                                     absl::Seconds(20));
  EXPECT_EQ(bad_link.exit_code, 1);
  EXPECT_THAT(bad_link.log, HasSubstr("serial:/dev/ttyS0"));
}

}  // namespace
}  // namespace diverlink
