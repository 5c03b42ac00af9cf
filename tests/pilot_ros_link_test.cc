// SPDX-License-Identifier: Apache-2.0
//
// Tests of the ROS 1 link (client/pilot/ros_aqua_link.h) against a private
// rosmaster that the suite starts on a free port and stops at the end: an
// in-process roscpp subscriber and, over TCPROS, `rostopic echo` in another
// process each check every field of every message (values, REP 103 signs,
// seq, stamp); argument errors; and, in a fresh process, that Create without
// a master is UNAVAILABLE naming the URI.
//
// roscpp allows ros::init once per process, and ctest runs each test in a
// process of its own while a plain run shares one: so every test here works
// either way, the suite's master is started before any ros::init, and the
// no-master test runs in a re-executed child (a "threadsafe" death test).
// A master or rostopic that cannot be started fails the tests, loudly.

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <poll.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <charconv>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <sstream>
#include <string>
#include <system_error>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "client/pilot/ros_aqua_link.h"
#include "geometry_msgs/TwistStamped.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "ros/callback_queue.h"
#include "ros/ros.h"

#ifndef DIVERLINK_ROSMASTER
#error "DIVERLINK_ROSMASTER: the rosmaster program (tests/pilot_links.cmake)"
#endif
#ifndef DIVERLINK_ROSTOPIC
#error "DIVERLINK_ROSTOPIC: the rostopic program (tests/pilot_links.cmake)"
#endif

namespace diverlink::pilot {
namespace {

using ::testing::HasSubstr;

constexpr char kNodeName[] = "aqua_link_test";

// A loopback TCP port that nothing listens on now: bound to learn a free
// number, then closed (rosmaster binds it a moment later).
int FreeTcpPort() {
  const int fd = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  sockaddr_in addr;
  std::memset(&addr, 0, sizeof(addr));
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t len = sizeof(addr);
  int port = 0;
  if (fd >= 0 &&
      bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) == 0 &&
      getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len) == 0) {
    port = ntohs(addr.sin_port);
  }
  if (fd >= 0) close(fd);
  return port;
}

// Points ROS at a master on `port` on loopback and keeps its files in
// `dir`. ROS_IP makes this node advertise 127.0.0.1, so that other
// processes reach it whatever the machine's host name resolves to.
void SetRosEnvironment(int port, const std::string& dir) {
  setenv("ROS_MASTER_URI", absl::StrCat("http://127.0.0.1:", port).c_str(), 1);
  setenv("ROS_IP", "127.0.0.1", 1);
  unsetenv("ROS_HOSTNAME");  // It would win over ROS_IP.
  unsetenv("ROS_NAMESPACE");
  setenv("ROS_HOME", dir.c_str(), 1);
  setenv("ROS_LOG_DIR", (dir + "/log").c_str(), 1);
  // rostopic writes each message as it comes, not when its buffer fills.
  setenv("PYTHONUNBUFFERED", "1", 1);
}

std::string MakeTempDir() {
  const char* base = std::getenv("TEST_TMPDIR");
  std::string pattern =
      absl::StrCat(base != nullptr ? base : "/tmp", "/aqua_ros_test.XXXXXX");
  if (mkdtemp(pattern.data()) == nullptr) return "";
  return pattern;
}

std::string FileTail(const std::string& path) {
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  const std::string all = text.str();
  return all.size() > 2000 ? all.substr(all.size() - 2000) : all;
}

// A child process (rosmaster, rostopic) that cannot outlive the test: it
// gets SIGTERM if this process dies, and Stop() ends and reaps it.
class Child {
 public:
  // Runs `argv` (argv[0] a path) with stderr, and stdout unless
  // `pipe_stdout`, appended to `log`. Fails if the program cannot be run.
  absl::Status Start(const std::vector<std::string>& argv,
                     const std::string& log, bool pipe_stdout) {
    std::vector<char*> args;
    for (const std::string& arg : argv) {
      args.push_back(const_cast<char*>(arg.c_str()));
    }
    args.push_back(nullptr);
    int out[2] = {-1, -1};
    if (pipe_stdout && pipe2(out, O_CLOEXEC) != 0) {
      return absl::InternalError(absl::StrCat("pipe: ", std::strerror(errno)));
    }
    // Closed by a successful exec; carries errno when exec fails.
    int exec_error[2];
    if (pipe2(exec_error, O_CLOEXEC) != 0) {
      return absl::InternalError(absl::StrCat("pipe: ", std::strerror(errno)));
    }
    const int log_fd =
        open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
    if (log_fd < 0) {
      return absl::InternalError(
          absl::StrCat("open ", log, ": ", std::strerror(errno)));
    }
    const pid_t parent = getpid();
    pid_t pid = fork();
    if (pid == 0) {
      // Only async-signal-safe calls until exec.
      prctl(PR_SET_PDEATHSIG, SIGTERM);
      if (getppid() != parent) _exit(127);
      dup2(pipe_stdout ? out[1] : log_fd, STDOUT_FILENO);
      dup2(log_fd, STDERR_FILENO);
      execv(args[0], args.data());
      const int error = errno;
      if (write(exec_error[1], &error, sizeof(error)) < 0) _exit(126);
      _exit(127);
    }
    close(log_fd);
    close(exec_error[1]);
    if (pipe_stdout) close(out[1]);
    if (pid < 0) {
      close(exec_error[0]);
      return absl::InternalError(absl::StrCat("fork: ", std::strerror(errno)));
    }
    int error = 0;
    const ssize_t n = read(exec_error[0], &error, sizeof(error));
    close(exec_error[0]);
    if (n > 0) {
      waitpid(pid, nullptr, 0);
      if (pipe_stdout) close(out[0]);
      return absl::FailedPreconditionError(
          absl::StrCat("cannot run ", argv[0], ": ", std::strerror(error),
                       " (install ros-core, or configure with "
                       "-DDIVERLINK_WITH_ROS=OFF)"));
    }
    pid_ = pid;
    stdout_fd_ = pipe_stdout ? out[0] : -1;
    return absl::OkStatus();
  }

  ~Child() { Stop(); }

  // Whether it still runs; reaps it (and keeps its status) once it ended.
  bool Running() {
    if (pid_ <= 0) return false;
    if (waitpid(pid_, &wait_status_, WNOHANG) == pid_) {
      pid_ = -1;
      return false;
    }
    return true;
  }

  // The exit status once it ended (waitpid's).
  int wait_status() const { return wait_status_; }

  // Waits up to `timeout` for it to end by itself.
  bool WaitForExit(absl::Duration timeout) {
    const absl::Time deadline = absl::Now() + timeout;
    while (Running()) {
      if (absl::Now() > deadline) return false;
      absl::SleepFor(absl::Milliseconds(20));
    }
    return true;
  }

  // SIGTERM, then SIGKILL if it has not ended within 5 s; always reaps.
  void Stop() {
    if (Running()) {
      kill(pid_, SIGTERM);
      if (!WaitForExit(absl::Seconds(5))) {
        kill(pid_, SIGKILL);
        waitpid(pid_, &wait_status_, 0);
        pid_ = -1;
      }
    }
    if (stdout_fd_ >= 0) {
      close(stdout_fd_);
      stdout_fd_ = -1;
    }
  }

  // The next line of its stdout, without "\n", or nullopt at `deadline` or
  // at end of output.
  std::optional<std::string> ReadLine(absl::Time deadline) {
    while (true) {
      if (const size_t eol = buffered_.find('\n'); eol != std::string::npos) {
        std::string line = buffered_.substr(0, eol);
        buffered_.erase(0, eol + 1);
        return line;
      }
      const absl::Duration left = deadline - absl::Now();
      if (left <= absl::ZeroDuration() || stdout_fd_ < 0) return std::nullopt;
      pollfd readable = {stdout_fd_, POLLIN, 0};
      if (poll(&readable, 1,
               static_cast<int>(absl::ToInt64Milliseconds(left)) + 1) <= 0) {
        continue;
      }
      char chunk[4096];
      const ssize_t n = read(stdout_fd_, chunk, sizeof(chunk));
      if (n <= 0) return std::nullopt;
      buffered_.append(chunk, static_cast<size_t>(n));
    }
  }

 private:
  pid_t pid_ = -1;
  int stdout_fd_ = -1;
  int wait_status_ = 0;
  std::string buffered_;
};

// Commands whose fields all differ and change each tick, so that a swapped
// or unsigned field shows. Stamps have nanoseconds, which ROS keeps.
AquaCommand TestCommand(uint64_t sequence) {
  const double k = static_cast<double>(sequence);
  AquaCommand command;
  command.roll = 0.125 * k;
  command.pitch = 0.5 - 0.0625 * k;
  command.yaw = 0.25 + 0.03125 * k;
  command.heave = -0.75 + 0.1 * k;
  command.speed = 0.9 - 0.2 * k;
  command.time = absl::FromUnixNanos(int64_t{1700000000123456789}) +
                 absl::Seconds(k) + absl::Nanoseconds(k);
  command.sequence = sequence;
  return command;
}

// Checks one received message against the documented mapping.
void ExpectMapped(const geometry_msgs::TwistStamped& message,
                  const AquaCommand& command) {
  const int64_t nanos = absl::ToUnixNanos(command.time);
  EXPECT_EQ(message.header.seq, command.sequence);
  EXPECT_EQ(message.header.stamp.sec, nanos / 1000000000);
  EXPECT_EQ(message.header.stamp.nsec, nanos % 1000000000);
  EXPECT_EQ(message.header.frame_id, "base_link");
  EXPECT_EQ(message.twist.linear.x, command.speed);
  EXPECT_EQ(message.twist.linear.y, 0);
  EXPECT_EQ(message.twist.linear.z, command.heave);
  EXPECT_EQ(message.twist.angular.x, command.roll);
  EXPECT_EQ(message.twist.angular.y, -command.pitch);
  EXPECT_EQ(message.twist.angular.z, -command.yaw);
}

// The suite's rosmaster, started once per process before ros::init (which
// the first Create does, reading the environment set here).
class RosAquaLinkTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new std::string(MakeTempDir());
    startup_error_ = new std::string();
    if (dir_->empty()) {
      *startup_error_ = absl::StrCat("mkdtemp: ", std::strerror(errno));
      return;
    }
    const int port = FreeTcpPort();
    SetRosEnvironment(port, *dir_);
    master_ = new Child();
    const std::string log = *dir_ + "/rosmaster.out";
    if (absl::Status started = master_->Start(
            {DIVERLINK_ROSMASTER, "--core", "-p", absl::StrCat(port)}, log,
            /*pipe_stdout=*/false);
        !started.ok()) {
      *startup_error_ = started.ToString();
      return;
    }
    // Create itself is the readiness probe: it is UNAVAILABLE until the
    // master answers, and may be called again (ros::init stays done).
    const absl::Time deadline = absl::Now() + absl::Seconds(30);
    absl::Status last;
    while (absl::Now() < deadline) {
      if (!master_->Running()) {
        *startup_error_ =
            absl::StrCat("rosmaster on port ", port, " exited with status ",
                         master_->wait_status(), ": ", FileTail(log));
        return;
      }
      absl::StatusOr<std::unique_ptr<RosAquaLink>> probe =
          RosAquaLink::Create("/aqua_test/probe", kNodeName);
      if (probe.ok()) return;
      last = probe.status();
      if (last.code() != absl::StatusCode::kUnavailable) break;
      absl::SleepFor(absl::Milliseconds(100));
    }
    *startup_error_ =
        absl::StrCat("rosmaster on port ", port,
                     " gave no link within 30 s: ", last.ToString(),
                     "; its output: ", FileTail(log));
  }

  static void TearDownTestSuite() {
    // Unregister from the master while it still runs, then stop it.
    if (ros::isStarted()) ros::shutdown();
    delete master_;
    master_ = nullptr;
    std::error_code ignored;
    if (!dir_->empty()) std::filesystem::remove_all(*dir_, ignored);
    delete dir_;
    delete startup_error_;
  }

  void SetUp() override {
    ASSERT_TRUE(startup_error_->empty())
        << "no ROS master for the test: " << *startup_error_;
  }

  static std::string* dir_;
  static std::string* startup_error_;
  static Child* master_;
};

std::string* RosAquaLinkTest::dir_ = nullptr;
std::string* RosAquaLinkTest::startup_error_ = nullptr;
Child* RosAquaLinkTest::master_ = nullptr;

// Waits until `link` has at least one subscriber connected, giving up early
// if the subscribing `child` (when there is one) has ended.
::testing::AssertionResult WaitForSubscriber(const RosAquaLink& link,
                                             absl::Duration timeout,
                                             Child* child = nullptr) {
  const absl::Time deadline = absl::Now() + timeout;
  while (link.NumSubscribers() == 0) {
    if (child != nullptr && !child->Running()) {
      return ::testing::AssertionFailure()
             << "the subscriber exited with status " << child->wait_status()
             << " before connecting to " << link.topic();
    }
    if (absl::Now() > deadline) {
      return ::testing::AssertionFailure()
             << "no subscriber connected to " << link.topic() << " within "
             << timeout;
    }
    absl::SleepFor(absl::Milliseconds(20));
  }
  return ::testing::AssertionSuccess();
}

TEST_F(RosAquaLinkTest, InProcessSubscriberGetsEveryFieldMapped) {
  // A queue of the test's own, so that only this loop runs callbacks.
  ros::CallbackQueue queue;
  ros::NodeHandle node;
  node.setCallbackQueue(&queue);
  std::vector<geometry_msgs::TwistStamped> received;
  ros::Subscriber subscriber = node.subscribe<geometry_msgs::TwistStamped>(
      "/aqua_test/in_process", 10,
      [&received](const geometry_msgs::TwistStamped::ConstPtr& message) {
        received.push_back(*message);
      });

  absl::StatusOr<std::unique_ptr<RosAquaLink>> link =
      RosAquaLink::Create("/aqua_test/in_process", kNodeName);
  ASSERT_TRUE(link.ok()) << link.status();
  EXPECT_EQ((*link)->topic(), "/aqua_test/in_process");
  ASSERT_TRUE(WaitForSubscriber(**link, absl::Seconds(10)));

  std::vector<AquaCommand> sent;
  for (uint64_t sequence = 1; sequence <= 5; ++sequence) {
    sent.push_back(TestCommand(sequence));
    ASSERT_TRUE((*link)->Send(sent.back()).ok());
    const absl::Time deadline = absl::Now() + absl::Seconds(5);
    while (received.size() < sent.size() && absl::Now() < deadline) {
      queue.callAvailable(ros::WallDuration(0.05));
    }
    ASSERT_EQ(received.size(), sent.size())
        << "message " << sequence << " did not arrive within 5 s";
  }
  for (size_t i = 0; i < sent.size(); ++i) {
    SCOPED_TRACE(absl::StrCat("message ", i + 1));
    ExpectMapped(received[i], sent[i]);
  }
}

// The signs on their own, one control at a time: the REP 103 reading of
// "roll right, pitch up, yaw right, rise, forward".
TEST_F(RosAquaLinkTest, SignsFollowRep103) {
  ros::CallbackQueue queue;
  ros::NodeHandle node;
  node.setCallbackQueue(&queue);
  std::vector<geometry_msgs::TwistStamped> received;
  ros::Subscriber subscriber = node.subscribe<geometry_msgs::TwistStamped>(
      "/aqua_test/signs", 10,
      [&received](const geometry_msgs::TwistStamped::ConstPtr& message) {
        received.push_back(*message);
      });
  absl::StatusOr<std::unique_ptr<RosAquaLink>> link =
      RosAquaLink::Create("/aqua_test/signs", kNodeName);
  ASSERT_TRUE(link.ok()) << link.status();
  ASSERT_TRUE(WaitForSubscriber(**link, absl::Seconds(10)));

  auto send = [&](AquaCommand command) {
    command.sequence = received.size() + 1;
    EXPECT_TRUE((*link)->Send(command).ok());
    const size_t want = received.size() + 1;
    const absl::Time deadline = absl::Now() + absl::Seconds(5);
    while (received.size() < want && absl::Now() < deadline) {
      queue.callAvailable(ros::WallDuration(0.05));
    }
    EXPECT_EQ(received.size(), want);
    return received.empty() ? geometry_msgs::TwistStamped() : received.back();
  };
  AquaCommand command;
  command.roll = 1;  // Right side down: +x by the right-hand rule.
  EXPECT_GT(send(command).twist.angular.x, 0);
  command = AquaCommand();
  command.pitch = 1;  // Nose up: -y, since +y about the left axis dips it.
  EXPECT_LT(send(command).twist.angular.y, 0);
  command = AquaCommand();
  command.yaw = 1;  // Turn right: -z, since +z is counter-clockwise.
  EXPECT_LT(send(command).twist.angular.z, 0);
  command = AquaCommand();
  command.heave = 1;  // Rise: +z is up.
  EXPECT_GT(send(command).twist.linear.z, 0);
  command = AquaCommand();
  command.speed = 1;  // Forward: +x.
  EXPECT_GT(send(command).twist.linear.x, 0);
}

// Over TCPROS to another process, which decodes with rospy: also shows that
// roscpp keeps header.seq as sent (it would renumber it from 0 otherwise).
TEST_F(RosAquaLinkTest, OtherProcessReceivesTheSameFields) {
  constexpr int kCount = 3;
  Child echo;
  const std::string log = *dir_ + "/rostopic.err";
  ASSERT_TRUE(echo.Start({DIVERLINK_ROSTOPIC, "echo", "-p", "-n",
                          absl::StrCat(kCount), "/aqua_test/wire"},
                         log, /*pipe_stdout=*/true)
                  .ok());

  absl::StatusOr<std::unique_ptr<RosAquaLink>> link =
      RosAquaLink::Create("/aqua_test/wire", kNodeName);
  ASSERT_TRUE(link.ok()) << link.status();
  // rostopic starts a Python interpreter first: allow it time.
  ASSERT_TRUE(WaitForSubscriber(**link, absl::Seconds(30), &echo))
      << "rostopic: " << FileTail(log);

  // rostopic -p prints a header row of field names, then one row per
  // message; each command waits for its row, since the publisher keeps only
  // the newest unsent message.
  std::vector<AquaCommand> sent;
  std::vector<std::string> rows;
  for (uint64_t sequence = 1; sequence <= kCount; ++sequence) {
    sent.push_back(TestCommand(sequence));
    ASSERT_TRUE((*link)->Send(sent.back()).ok());
    const absl::Time deadline = absl::Now() + absl::Seconds(10);
    while (rows.size() < sent.size() + 1) {
      std::optional<std::string> line = echo.ReadLine(deadline);
      ASSERT_TRUE(line.has_value())
          << "rostopic printed no row for message " << sequence
          << " within 10 s; its stderr: " << FileTail(log);
      rows.push_back(*line);
    }
  }
  ASSERT_TRUE(echo.WaitForExit(absl::Seconds(10)))
      << "rostopic -n " << kCount << " did not exit";
  EXPECT_TRUE(WIFEXITED(echo.wait_status()) &&
              WEXITSTATUS(echo.wait_status()) == 0)
      << "rostopic status " << echo.wait_status() << ": " << FileTail(log);

  const std::vector<std::string> names = absl::StrSplit(rows[0], ',');
  for (size_t i = 0; i < sent.size(); ++i) {
    SCOPED_TRACE(absl::StrCat("row ", rows[i + 1]));
    const std::vector<std::string> cells = absl::StrSplit(rows[i + 1], ',');
    ASSERT_EQ(cells.size(), names.size()) << rows[0];
    std::map<std::string, std::string> field;
    for (size_t c = 0; c < names.size(); ++c) field[names[c]] = cells[c];
    // Doubles as Python's repr, which reads back to the same double.
    auto number = [&field](const std::string& name) {
      double value = std::numeric_limits<double>::quiet_NaN();
      const std::string& text = field["field." + name];
      EXPECT_EQ(
          std::from_chars(text.data(), text.data() + text.size(), value).ec,
          std::errc())
          << name << " = \"" << text << "\"";
      return value;
    };
    geometry_msgs::TwistStamped message;
    ASSERT_TRUE(
        absl::SimpleAtoi(field["field.header.seq"], &message.header.seq));
    int64_t stamp = 0;  // rostopic -p prints the stamp in nanoseconds.
    ASSERT_TRUE(absl::SimpleAtoi(field["field.header.stamp"], &stamp));
    message.header.stamp.fromNSec(static_cast<uint64_t>(stamp));
    message.header.frame_id = field["field.header.frame_id"];
    message.twist.linear.x = number("twist.linear.x");
    message.twist.linear.y = number("twist.linear.y");
    message.twist.linear.z = number("twist.linear.z");
    message.twist.angular.x = number("twist.angular.x");
    message.twist.angular.y = number("twist.angular.y");
    message.twist.angular.z = number("twist.angular.z");
    ExpectMapped(message, sent[i]);
  }
}

TEST_F(RosAquaLinkTest, BadArgumentsAreRefused) {
  absl::StatusOr<std::unique_ptr<RosAquaLink>> link =
      RosAquaLink::Create("bad topic!", kNodeName);
  EXPECT_EQ(link.status().code(), absl::StatusCode::kInvalidArgument)
      << link.status();
  EXPECT_THAT(link.status().message(), HasSubstr("\"bad topic!\""));

  link = RosAquaLink::Create("/aqua_test/args", "a/b");
  EXPECT_EQ(link.status().code(), absl::StatusCode::kInvalidArgument)
      << link.status();
  EXPECT_THAT(link.status().message(), HasSubstr("\"a/b\""));

  // ROS already runs as kNodeName (the suite's probe): a second name is a
  // caller's mistake, not something to ignore.
  link = RosAquaLink::Create("/aqua_test/args", "another_node");
  EXPECT_EQ(link.status().code(), absl::StatusCode::kFailedPrecondition)
      << link.status();
  EXPECT_THAT(link.status().message(), HasSubstr(kNodeName));

  link = RosAquaLink::Create("/aqua_test/args", kNodeName);
  ASSERT_TRUE(link.ok()) << link.status();
  AquaCommand command;
  command.sequence = 9;
  command.yaw = std::numeric_limits<double>::infinity();
  absl::Status status = (*link)->Send(command);
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << status;
  EXPECT_THAT(status.message(), HasSubstr("/aqua_test/args"));
  EXPECT_THAT(status.message(), HasSubstr("command 9"));

  command.yaw = 0;
  command.time = absl::UnixEpoch() - absl::Seconds(1);
  status = (*link)->Send(command);
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << status;
  command.time = absl::FromUnixSeconds(int64_t{1} << 32);
  status = (*link)->Send(command);
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << status;
  command.time = absl::UnixEpoch();
  EXPECT_TRUE((*link)->Send(command).ok());
}

// In a re-executed child (not this process, whose ROS may already know a
// master), with ROS_MASTER_URI on a port where nothing listens.
TEST(RosAquaLinkNoMasterTest, CreateIsUnavailableNamingTheMasterUri) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  EXPECT_EXIT(
      {
        const std::string dir = MakeTempDir();
        const std::string uri =
            absl::StrCat("http://127.0.0.1:", FreeTcpPort());
        SetRosEnvironment(0, dir);
        setenv("ROS_MASTER_URI", uri.c_str(), 1);
        const absl::StatusOr<std::unique_ptr<RosAquaLink>> link =
            RosAquaLink::Create("/aqua_test/no_master", kNodeName);
        std::fprintf(stderr, "%s\n", link.status().ToString().c_str());
        const bool named = absl::StrContains(link.status().message(), uri);
        std::error_code ignored;
        std::filesystem::remove_all(dir, ignored);
        _exit(link.status().code() == absl::StatusCode::kUnavailable && named
                  ? 0
                  : 1);
      },
      ::testing::ExitedWithCode(0),
      "UNAVAILABLE: no ROS master answers at http://127\\.0\\.0\\.1:[0-9]+ "
      "\\(ROS_MASTER_URI\\)");
}

}  // namespace
}  // namespace diverlink::pilot
