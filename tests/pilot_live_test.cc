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

namespace diverlink {
namespace {

using ::testing::HasSubstr;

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

TEST(PilotLiveTest, PlaysAFolderAndCommandsAtTheControlRate) {
  // 2.5 s of camera.
  const std::string frames = RenderedFolder(25);
  ASSERT_FALSE(frames.empty());

  const int sock = socket(AF_INET, SOCK_DGRAM, 0);
  ASSERT_GE(sock, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ASSERT_EQ(bind(sock, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)), 0);
  socklen_t len = sizeof(addr);
  ASSERT_EQ(getsockname(sock, reinterpret_cast<sockaddr*>(&addr), &len), 0);
  timeval wait{0, 200000};
  setsockopt(sock, SOL_SOCKET, SO_RCVTIMEO, &wait, sizeof(wait));

  auto server = testing::ServerProcess::Start({});
  ASSERT_TRUE(server.ok()) << server.status();
  const std::string log = testing::MakeTempDir() + "/pilot.jsonl";
  std::atomic<bool> done{false};
  testing::ExitResult exit{};
  std::thread pilot([&] {
    exit = testing::RunToExit(
        kPilot,
        {"--server=" + (*server)->address(), "--camera=dir:" + frames,
         absl::StrCat("--link=udp:127.0.0.1:", ntohs(addr.sin_port)),
         "--session_id=live-test", "--log=" + log, "--quiet"},
        absl::Seconds(60));
    done = true;
  });
  std::vector<std::string> datagrams;
  char buffer[512];
  while (!done.load()) {
    const ssize_t n = recv(sock, buffer, sizeof(buffer), 0);
    if (n > 0) datagrams.emplace_back(buffer, static_cast<size_t>(n));
  }
  pilot.join();
  // The last datagrams may still be queued.
  for (ssize_t n; (n = recv(sock, buffer, sizeof(buffer), 0)) > 0;) {
    datagrams.emplace_back(buffer, static_cast<size_t>(n));
  }
  close(sock);
  ASSERT_EQ(exit.exit_code, 0) << exit.log;

  // Commands while the frames played, then the closing hover, in sequence
  // from 1 and in time order. (How many per second is wall-clock timing,
  // which no test asserts; the closed-loop test checks the 20 Hz ticks in
  // sim time.)
  ASSERT_GE(datagrams.size(), 2u) << exit.log;
  for (size_t i = 0; i < datagrams.size(); ++i) {
    EXPECT_EQ(Field(datagrams[i], "sequence"), static_cast<double>(i + 1))
        << datagrams[i];
    if (i > 0) {
      EXPECT_GE(Field(datagrams[i], "timestamp"),
                Field(datagrams[i - 1], "timestamp"));
    }
  }
  // Left hovering.
  for (const char* control : {"roll", "pitch", "yaw", "heave", "speed"}) {
    EXPECT_EQ(Field(datagrams.back(), control), 0.0) << datagrams.back();
  }
  std::ifstream in(log);
  const std::string text((std::istreambuf_iterator<char>(in)),
                         std::istreambuf_iterator<char>());
  EXPECT_THAT(text, HasSubstr("\"event\":\"session_opened\""));
  EXPECT_THAT(text, HasSubstr("\"task\":\"FOLLOW\""));
  EXPECT_EQ((*server)->Stop(), 0) << (*server)->Log();
}

// Footage without a robot (the demo on a user's own video): every frame is
// streamed and answered, and the closing line says what the server saw.
TEST(PilotLiveTest, ADryRunOnFootageStreamsEveryFrameAndSaysWhatItSaw) {
  const std::string frames = RenderedFolder(12);
  ASSERT_FALSE(frames.empty());
  auto server = testing::ServerProcess::Start({});
  ASSERT_TRUE(server.ok()) << server.status();
  const std::string log = testing::MakeTempDir() + "/pilot.jsonl";
  const testing::ExitResult exit = testing::RunToExit(
      kPilot,
      {"--server=" + (*server)->address(), "--camera=dir:" + frames,
       "--link=none", "--session_id=dry-run", "--log=" + log, "--quiet"},
      absl::Seconds(60));
  ASSERT_EQ(exit.exit_code, 0) << exit.log;
  EXPECT_THAT(exit.log, HasSubstr("12 frames streamed (0 skipped while "
                                  "behind), 12 results, diver seen in "));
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
  const int sock = socket(AF_INET, SOCK_DGRAM, 0);
  ASSERT_GE(sock, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ASSERT_EQ(bind(sock, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)), 0);
  socklen_t len = sizeof(addr);
  ASSERT_EQ(getsockname(sock, reinterpret_cast<sockaddr*>(&addr), &len), 0);
  timeval wait{0, 100000};
  setsockopt(sock, SOL_SOCKET, SO_RCVTIMEO, &wait, sizeof(wait));

  auto server = testing::ServerProcess::Start({});
  ASSERT_TRUE(server.ok()) << server.status();
  const std::string address = (*server)->address();
  const std::string log = testing::MakeTempDir() + "/pilot.jsonl";
  std::atomic<bool> done{false};
  testing::ExitResult exit{};
  std::thread pilot([&] {
    exit = testing::RunToExit(
        kPilot,
        {"--server=" + address, "--camera=dir:" + frames,
         absl::StrCat("--link=udp:127.0.0.1:", ntohs(addr.sin_port)),
         "--session_id=fault-test", "--log=" + log, "--quiet"},
        absl::Seconds(90));
    done = true;
  });
  std::vector<std::string> datagrams;
  auto receive = [&] {
    char buffer[512];
    const ssize_t n = recv(sock, buffer, sizeof(buffer), 0);
    if (n > 0) datagrams.emplace_back(buffer, static_cast<size_t>(n));
  };
  auto moving = [](const std::string& d) {
    for (const char* control : {"pitch", "yaw", "heave", "speed"}) {
      if (Field(d, control) != 0.0) return true;
    }
    return false;
  };
  // Following: wait for a command that moves the robot.
  while (!done.load() && (datagrams.empty() || !moving(datagrams.back()))) {
    receive();
  }
  ASSERT_FALSE(done.load()) << "the robot never moved: " << exit.log;
  const size_t at_kill = datagrams.size();
  (*server)->Kill();
  const absl::Time killed = absl::Now();
  // Two seconds without a server.
  while (absl::Now() - killed < absl::Seconds(2)) receive();
  const size_t at_restart = datagrams.size();
  auto restarted = testing::ServerProcess::Start({"--listen=" + address});
  ASSERT_TRUE(restarted.ok()) << restarted.status();
  while (!done.load()) receive();
  pilot.join();
  for (int i = 0; i < 20; ++i) receive();
  close(sock);
  ASSERT_EQ(exit.exit_code, 0) << exit.log;

  // While the server was gone the robot was brought to hover and kept
  // there (the commands kept coming, at the control rate).
  ASSERT_GT(at_restart, at_kill + 10);
  EXPECT_FALSE(moving(datagrams[at_restart - 1])) << datagrams[at_restart - 1];
  size_t first_hover = at_kill;
  while (first_hover < at_restart && moving(datagrams[first_hover]))
    ++first_hover;
  ASSERT_LT(first_hover, at_restart);
  for (size_t i = first_hover; i < at_restart; ++i)
    EXPECT_FALSE(moving(datagrams[i])) << i << ": " << datagrams[i];
  std::printf("hover %.0f ms after the kill (command %zu of %zu)\n",
              1000 * (Field(datagrams[first_hover], "timestamp") -
                      absl::ToUnixMicros(killed) / 1e6),
              first_hover - at_kill, at_restart - at_kill);
  // Reconnected by itself, to a server that starts the session afresh.
  std::ifstream in(log);
  const std::string text((std::istreambuf_iterator<char>(in)),
                         std::istreambuf_iterator<char>());
  EXPECT_THAT(text, HasSubstr("\"event\":\"link_dropped\""));
  size_t opened = 0;
  for (size_t at = 0; (at = text.find("\"event\":\"session_opened\"", at)) !=
                      std::string::npos;
       ++at) {
    ++opened;
  }
  EXPECT_EQ(opened, 2u) << text;
  EXPECT_THAT(text, HasSubstr("\"resumed\":false"));
  EXPECT_EQ((*restarted)->Stop(), 0) << (*restarted)->Log();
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
