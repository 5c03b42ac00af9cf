// SPDX-License-Identifier: Apache-2.0
//
// Tests of the UDP JSON link (client/pilot/udp_aqua_link.h): the exact
// documented line, and real datagrams through loopback received by a socket
// here and parsed field by field; address errors; out-of-range values sent
// as given; non-finite values refused; "no listener" reported as
// UNAVAILABLE.

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <unistd.h>

#include <cerrno>
#include <charconv>
#include <chrono>
#include <cstdint>
#include <cstring>
#include <limits>
#include <map>
#include <memory>
#include <regex>
#include <string>
#include <system_error>
#include <thread>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "client/pilot/udp_aqua_link.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace diverlink::pilot {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;

// A UDP socket bound to 127.0.0.1 on a port the kernel picks, standing in
// for the bridge on the robot.
class Receiver {
 public:
  Receiver() {
    fd_ = socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    EXPECT_GE(fd_, 0) << std::strerror(errno);
    sockaddr_in addr;
    std::memset(&addr, 0, sizeof(addr));
    addr.sin_family = AF_INET;
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    addr.sin_port = 0;
    EXPECT_EQ(bind(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)), 0)
        << std::strerror(errno);
    socklen_t len = sizeof(addr);
    EXPECT_EQ(getsockname(fd_, reinterpret_cast<sockaddr*>(&addr), &len), 0);
    port_ = ntohs(addr.sin_port);
    // A bounded wait: a lost datagram fails the test instead of hanging it.
    timeval timeout = {2, 0};
    EXPECT_EQ(
        setsockopt(fd_, SOL_SOCKET, SO_RCVTIMEO, &timeout, sizeof(timeout)), 0);
  }
  ~Receiver() { close(fd_); }

  int port() const { return port_; }

  absl::StatusOr<std::string> Receive() {
    char buffer[65536];
    const ssize_t n = recv(fd_, buffer, sizeof(buffer), 0);
    if (n < 0) {
      return absl::DeadlineExceededError(
          absl::StrCat("no datagram within 2 s: ", std::strerror(errno)));
    }
    return std::string(buffer, static_cast<size_t>(n));
  }

 private:
  int fd_ = -1;
  int port_ = 0;
};

// A port with no listener: bound once to learn a free number, then closed.
int UnusedUdpPort() {
  Receiver probe;
  return probe.port();
}

// Parses a flat JSON object whose values are all numbers, the only shape
// the schema uses, strictly (RFC 8259 number syntax, no spaces, one
// trailing newline). Returns (key, number text) pairs in their order.
absl::StatusOr<std::vector<std::pair<std::string, std::string>>> ParseLine(
    const std::string& line) {
  static const std::regex kMember(
      R"re("([a-z]+)":(-?(?:0|[1-9][0-9]*)(?:\.[0-9]+)?(?:[eE][+-]?[0-9]+)?))re");
  if (line.size() < 3 || line.front() != '{' ||
      line.substr(line.size() - 2) != "}\n") {
    return absl::InvalidArgumentError(absl::StrCat("not {...}\\n: ", line));
  }
  const std::string body = line.substr(1, line.size() - 3);
  std::vector<std::pair<std::string, std::string>> members;
  size_t at = 0;
  while (at < body.size()) {
    std::smatch match;
    const std::string rest = body.substr(at);
    if (!std::regex_search(rest, match, kMember,
                           std::regex_constants::match_continuous)) {
      return absl::InvalidArgumentError(
          absl::StrCat("bad member at ", at, " in ", line));
    }
    members.emplace_back(match[1].str(), match[2].str());
    at += static_cast<size_t>(match.length(0));
    if (at < body.size()) {
      if (body[at] != ',') {
        return absl::InvalidArgumentError(
            absl::StrCat("expected ',' at ", at, " in ", line));
      }
      ++at;
      if (at == body.size()) {
        return absl::InvalidArgumentError(
            absl::StrCat("trailing ',' in ", line));
      }
    }
  }
  return members;
}

double ToDouble(const std::string& text) {
  double value = std::numeric_limits<double>::quiet_NaN();
  const auto result =
      std::from_chars(text.data(), text.data() + text.size(), value);
  EXPECT_EQ(result.ec, std::errc()) << text;
  EXPECT_EQ(result.ptr, text.data() + text.size()) << text;
  return value;
}

// The timestamp text as integer microseconds, read digit by digit so that
// the check is exact (a double would round 16 significant digits).
int64_t ToUnixMicros(const std::string& text) {
  static const std::regex kSeconds(R"re((-?)([0-9]+)\.([0-9]{6}))re");
  std::smatch match;
  EXPECT_TRUE(std::regex_match(text, match, kSeconds))
      << "timestamp " << text << " is not seconds with six decimals";
  if (match.empty()) return 0;
  int64_t seconds = 0;
  int64_t micros = 0;
  EXPECT_TRUE(absl::SimpleAtoi(match[2].str(), &seconds));
  EXPECT_TRUE(absl::SimpleAtoi(match[3].str(), &micros));
  const int64_t total = seconds * 1000000 + micros;
  return match[1].str().empty() ? total : -total;
}

// A received command, field by field.
struct Received {
  std::vector<std::string> keys;
  std::map<std::string, std::string> values;
};

Received Decode(const std::string& line) {
  Received received;
  absl::StatusOr<std::vector<std::pair<std::string, std::string>>> members =
      ParseLine(line);
  EXPECT_TRUE(members.ok()) << members.status();
  if (!members.ok()) return received;
  for (const auto& [key, value] : *members) {
    received.keys.push_back(key);
    received.values[key] = value;
  }
  return received;
}

AquaCommand Command(double roll, double pitch, double yaw, double heave,
                    double speed, absl::Time time, uint64_t sequence) {
  AquaCommand command;
  command.roll = roll;
  command.pitch = pitch;
  command.yaw = yaw;
  command.heave = heave;
  command.speed = speed;
  command.time = time;
  command.sequence = sequence;
  return command;
}

TEST(AquaCommandJsonTest, IsTheDocumentedLine) {
  const AquaCommand command =
      Command(0.25, -0.5, 1, -1, 0.125,
              absl::FromUnixMicros(int64_t{1700000000123456}), 42);
  EXPECT_EQ(AquaCommandJson(command),
            "{\"roll\":0.250000,\"pitch\":-0.500000,\"yaw\":1.000000,"
            "\"heave\":-1.000000,\"speed\":0.125000,"
            "\"timestamp\":1700000000.123456,\"sequence\":42}\n");
}

TEST(AquaCommandJsonTest, TimestampKeepsLeadingZerosOfMicroseconds) {
  AquaCommand command;
  command.time = absl::FromUnixMicros(int64_t{1700000000000005});
  EXPECT_THAT(AquaCommandJson(command),
              HasSubstr("\"timestamp\":1700000000.000005,"));
  command.time = absl::UnixEpoch();
  EXPECT_THAT(AquaCommandJson(command), HasSubstr("\"timestamp\":0.000000,"));
  // Sub-microsecond parts are truncated, never rounded up into the next
  // second's text.
  command.time = absl::FromUnixNanos(int64_t{1700000000999999999});
  EXPECT_THAT(AquaCommandJson(command),
              HasSubstr("\"timestamp\":1700000000.999999,"));
}

TEST(AquaCommandJsonTest, ValuesRoundToSixDecimals) {
  AquaCommand command;
  command.roll = 1.0 / 3;
  command.pitch = -2.0 / 3;
  command.yaw = 1e-7;
  command.sequence = std::numeric_limits<uint64_t>::max();
  const std::string json = AquaCommandJson(command);
  EXPECT_THAT(json, HasSubstr("\"roll\":0.333333,"));
  EXPECT_THAT(json, HasSubstr("\"pitch\":-0.666667,"));
  EXPECT_THAT(json, HasSubstr("\"yaw\":0.000000,"));
  EXPECT_THAT(json, HasSubstr("\"sequence\":18446744073709551615}"));
}

TEST(AquaCommandJsonTest, NonFiniteValuesAreNullSoTheLineStaysJson) {
  AquaCommand command;
  command.roll = std::numeric_limits<double>::quiet_NaN();
  command.speed = -std::numeric_limits<double>::infinity();
  const std::string json = AquaCommandJson(command);
  EXPECT_THAT(json, HasSubstr("\"roll\":null,"));
  EXPECT_THAT(json, HasSubstr("\"speed\":null,"));
}

TEST(UdpAquaLinkTest, SendsOneJsonDatagramPerCommand) {
  Receiver receiver;
  const std::string address = absl::StrCat("127.0.0.1:", receiver.port());
  absl::StatusOr<std::unique_ptr<UdpAquaLink>> link =
      UdpAquaLink::Create(address);
  ASSERT_TRUE(link.ok()) << link.status();
  EXPECT_EQ((*link)->address(), address);

  // Eighths are exact at six decimals, so each field compares exactly.
  const absl::Time start =
      absl::FromUnixMicros(absl::ToUnixMicros(absl::Now()));
  std::vector<AquaCommand> sent;
  for (int i = 1; i <= 5; ++i) {
    const double k = i / 8.0;
    sent.push_back(
        Command(k, -k, 0.5 - k, k - 0.25, 1 - k,
                start + absl::Milliseconds(100 * i) + absl::Microseconds(i),
                static_cast<uint64_t>(i)));
    ASSERT_TRUE((*link)->Send(sent.back()).ok());
  }

  for (const AquaCommand& expected : sent) {
    absl::StatusOr<std::string> datagram = receiver.Receive();
    ASSERT_TRUE(datagram.ok()) << datagram.status();
    // One datagram is exactly one line.
    EXPECT_EQ(datagram->find('\n'), datagram->size() - 1) << *datagram;
    const Received got = Decode(*datagram);
    EXPECT_THAT(got.keys, ElementsAre("roll", "pitch", "yaw", "heave", "speed",
                                      "timestamp", "sequence"))
        << *datagram;
    if (got.keys.size() != 7) continue;
    EXPECT_EQ(ToDouble(got.values.at("roll")), expected.roll) << *datagram;
    EXPECT_EQ(ToDouble(got.values.at("pitch")), expected.pitch) << *datagram;
    EXPECT_EQ(ToDouble(got.values.at("yaw")), expected.yaw) << *datagram;
    EXPECT_EQ(ToDouble(got.values.at("heave")), expected.heave) << *datagram;
    EXPECT_EQ(ToDouble(got.values.at("speed")), expected.speed) << *datagram;
    EXPECT_EQ(ToUnixMicros(got.values.at("timestamp")),
              absl::ToUnixMicros(expected.time))
        << *datagram;
    EXPECT_EQ(got.values.at("sequence"), absl::StrCat(expected.sequence))
        << *datagram;
  }
}

TEST(UdpAquaLinkTest, ResolvesAHostName) {
  Receiver receiver;
  absl::StatusOr<std::unique_ptr<UdpAquaLink>> link =
      UdpAquaLink::Create(absl::StrCat("localhost:", receiver.port()));
  ASSERT_TRUE(link.ok()) << link.status();
  AquaCommand command;
  command.sequence = 7;
  ASSERT_TRUE((*link)->Send(command).ok());
  absl::StatusOr<std::string> datagram = receiver.Receive();
  ASSERT_TRUE(datagram.ok()) << datagram.status();
  EXPECT_EQ(*datagram, AquaCommandJson(command));
}

// Clamping is the controller's job; the link is a faithful wire.
TEST(UdpAquaLinkTest, OutOfRangeValuesAreSentAsGiven) {
  Receiver receiver;
  absl::StatusOr<std::unique_ptr<UdpAquaLink>> link =
      UdpAquaLink::Create(absl::StrCat("127.0.0.1:", receiver.port()));
  ASSERT_TRUE(link.ok()) << link.status();
  const AquaCommand command =
      Command(1.5, -2, 3.25, -1.125, 100, absl::FromUnixSeconds(1), 1);
  ASSERT_TRUE((*link)->Send(command).ok());
  absl::StatusOr<std::string> datagram = receiver.Receive();
  ASSERT_TRUE(datagram.ok()) << datagram.status();
  const Received got = Decode(*datagram);
  ASSERT_EQ(got.keys.size(), 7u) << *datagram;
  EXPECT_EQ(ToDouble(got.values.at("roll")), 1.5);
  EXPECT_EQ(ToDouble(got.values.at("pitch")), -2);
  EXPECT_EQ(ToDouble(got.values.at("yaw")), 3.25);
  EXPECT_EQ(ToDouble(got.values.at("heave")), -1.125);
  EXPECT_EQ(ToDouble(got.values.at("speed")), 100);
}

TEST(UdpAquaLinkTest, NonFiniteCommandIsRefusedAndNothingIsSent) {
  Receiver receiver;
  const std::string address = absl::StrCat("127.0.0.1:", receiver.port());
  absl::StatusOr<std::unique_ptr<UdpAquaLink>> link =
      UdpAquaLink::Create(address);
  ASSERT_TRUE(link.ok()) << link.status();
  AquaCommand command;
  command.sequence = 3;
  command.heave = std::numeric_limits<double>::quiet_NaN();
  const absl::Status status = (*link)->Send(command);
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << status;
  EXPECT_THAT(status.message(), HasSubstr(address));
  EXPECT_THAT(status.message(), HasSubstr("command 3"));
  // The next good command is the first datagram to arrive.
  command.heave = 0;
  command.sequence = 4;
  ASSERT_TRUE((*link)->Send(command).ok());
  absl::StatusOr<std::string> datagram = receiver.Receive();
  ASSERT_TRUE(datagram.ok()) << datagram.status();
  EXPECT_EQ(*datagram, AquaCommandJson(command));
}

TEST(UdpAquaLinkTest, MalformedAddressIsInvalidArgumentNamingIt) {
  for (const std::string address :
       {"", "127.0.0.1", ":9000", "127.0.0.1:", "127.0.0.1:0",
        "127.0.0.1:65536", "127.0.0.1:-1", "127.0.0.1:+80", "127.0.0.1: 80",
        "127.0.0.1:80x", "127.0.0.1:99999999999999999999", "bad host!:9000"}) {
    absl::StatusOr<std::unique_ptr<UdpAquaLink>> link =
        UdpAquaLink::Create(address);
    EXPECT_EQ(link.status().code(), absl::StatusCode::kInvalidArgument)
        << "\"" << address << "\": " << link.status();
    EXPECT_THAT(link.status().message(), HasSubstr("\"" + address + "\""));
  }
}

// With no bridge listening, loopback answers each datagram with ICMP port
// unreachable, which the connected socket reports on a following send.
TEST(UdpAquaLinkTest, NoListenerIsReportedAsUnavailable) {
  const std::string address = absl::StrCat("127.0.0.1:", UnusedUdpPort());
  absl::StatusOr<std::unique_ptr<UdpAquaLink>> link =
      UdpAquaLink::Create(address);
  ASSERT_TRUE(link.ok()) << link.status();
  absl::Status status;
  AquaCommand command;
  for (int i = 0; i < 100 && status.ok(); ++i) {
    command.sequence = static_cast<uint64_t>(i + 1);
    status = (*link)->Send(command);
    if (status.ok()) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_EQ(status.code(), absl::StatusCode::kUnavailable) << status;
  EXPECT_THAT(status.message(), HasSubstr(address));
  EXPECT_THAT(status.message(), HasSubstr("Connection refused"));
}

}  // namespace
}  // namespace diverlink::pilot
