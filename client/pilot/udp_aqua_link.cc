// SPDX-License-Identifier: Apache-2.0
//
// UdpAquaLink: resolves "host:port" once, connects a non-blocking UDP socket
// to it, and writes one JSON line per command.

#include "client/pilot/udp_aqua_link.h"

#include <netdb.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/types.h>
#include <unistd.h>

#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <memory>
#include <string>
#include <utility>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "absl/time/time.h"

namespace diverlink::pilot {
namespace {

// strerror() may share a buffer between threads; the GNU strerror_r returns
// a pointer to the text (its own or one written into `buffer`).
std::string ErrnoText(int error) {
  char buffer[128];
  return strerror_r(error, buffer, sizeof(buffer));
}

// Appends `value` with six decimals. std::to_chars, unlike printf, ignores
// the C locale, so a pilot started under a decimal-comma locale still writes
// JSON.
void AppendFixed6(double value, std::string* out) {
  if (!std::isfinite(value)) {
    out->append("null");
    return;
  }
  // The longest finite double in fixed notation: 309 integer digits, sign,
  // point and six decimals.
  char buffer[330];
  const std::to_chars_result result = std::to_chars(
      buffer, buffer + sizeof(buffer), value, std::chars_format::fixed, 6);
  out->append(buffer, result.ptr);
}

// Unix seconds with exactly six decimals from integer microseconds, so the
// timestamp is not rounded through a double (which has only ~15.9
// significant digits: 10 of seconds and 6 of microseconds is at its limit).
void AppendUnixSeconds(absl::Time time, std::string* out) {
  const int64_t micros = absl::ToUnixMicros(time);
  // Magnitude as unsigned so that INT64_MIN does not overflow on negation.
  uint64_t magnitude = static_cast<uint64_t>(micros);
  if (micros < 0) {
    out->push_back('-');
    magnitude = ~magnitude + 1;
  }
  const std::string fraction = absl::StrCat(magnitude % 1000000);
  absl::StrAppend(out, magnitude / 1000000, ".",
                  std::string(6 - fraction.size(), '0'), fraction);
}

// Splits "host:port" at its last colon and checks the port; the host is
// checked by the resolver.
absl::Status ParseAddress(const std::string& address, std::string* host,
                          uint16_t* port) {
  const size_t colon = address.rfind(':');
  if (colon == std::string::npos || colon == 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("UDP address \"", address,
                     "\" is not host:port (e.g. 127.0.0.1:9000)"));
  }
  const absl::string_view port_text =
      absl::string_view(address).substr(colon + 1);
  uint32_t value = 0;
  // SimpleAtoi accepts a sign and surrounding spaces; a port is digits only.
  const bool digits_only =
      !port_text.empty() &&
      port_text.find_first_not_of("0123456789") == absl::string_view::npos;
  if (!digits_only || !absl::SimpleAtoi(port_text, &value) || value == 0 ||
      value > 65535) {
    return absl::InvalidArgumentError(
        absl::StrCat("UDP address \"", address, "\": port \"", port_text,
                     "\" is not a number in 1..65535"));
  }
  *host = address.substr(0, colon);
  *port = static_cast<uint16_t>(value);
  return absl::OkStatus();
}

}  // namespace

std::string AquaCommandJson(const AquaCommand& command) {
  std::string json;
  json.reserve(160);
  json.append("{\"roll\":");
  AppendFixed6(command.roll, &json);
  json.append(",\"pitch\":");
  AppendFixed6(command.pitch, &json);
  json.append(",\"yaw\":");
  AppendFixed6(command.yaw, &json);
  json.append(",\"heave\":");
  AppendFixed6(command.heave, &json);
  json.append(",\"speed\":");
  AppendFixed6(command.speed, &json);
  json.append(",\"timestamp\":");
  AppendUnixSeconds(command.time, &json);
  absl::StrAppend(&json, ",\"sequence\":", command.sequence, "}\n");
  return json;
}

absl::StatusOr<std::unique_ptr<UdpAquaLink>> UdpAquaLink::Create(
    const std::string& address) {
  std::string host;
  uint16_t port = 0;
  if (absl::Status parsed = ParseAddress(address, &host, &port); !parsed.ok()) {
    return parsed;
  }

  // IPv4 only: "localhost" may list ::1 first, and the robot's bridge
  // listens on IPv4. The numeric port spares the resolver a services lookup.
  addrinfo hints;
  std::memset(&hints, 0, sizeof(hints));
  hints.ai_family = AF_INET;
  hints.ai_socktype = SOCK_DGRAM;
  hints.ai_protocol = IPPROTO_UDP;
  hints.ai_flags = AI_NUMERICSERV;
  addrinfo* found = nullptr;
  const std::string port_text = absl::StrCat(port);
  if (const int error =
          getaddrinfo(host.c_str(), port_text.c_str(), &hints, &found);
      error != 0) {
    std::string text = error == EAI_SYSTEM ? ErrnoText(errno)
                                           : std::string(gai_strerror(error));
    std::string message =
        absl::StrCat("UDP address \"", address, "\": cannot resolve host \"",
                     host, "\" to IPv4: ", text);
    // Only a temporary resolver failure is worth retrying.
    if (error == EAI_AGAIN) return absl::UnavailableError(message);
    return absl::InvalidArgumentError(message);
  }
  std::unique_ptr<addrinfo, decltype(&freeaddrinfo)> found_owner(found,
                                                                 &freeaddrinfo);

  // Non-blocking, so that Send can never stall the control loop, and
  // close-on-exec, so that children of the pilot do not hold the socket.
  const int fd =
      socket(AF_INET, SOCK_DGRAM | SOCK_NONBLOCK | SOCK_CLOEXEC, IPPROTO_UDP);
  if (fd < 0) {
    return absl::UnavailableError(
        absl::StrCat("UDP link to ", address, ": socket: ", ErrnoText(errno)));
  }
  // Connecting a UDP socket sends nothing; it fixes the destination and lets
  // the kernel report ICMP errors (no listener) on later sends.
  if (connect(fd, found->ai_addr, found->ai_addrlen) != 0) {
    const int error = errno;
    close(fd);
    return absl::UnavailableError(
        absl::StrCat("UDP link to ", address, ": connect: ", ErrnoText(error)));
  }
  return std::unique_ptr<UdpAquaLink>(new UdpAquaLink(address, fd));
}

UdpAquaLink::UdpAquaLink(std::string address, int fd)
    : address_(std::move(address)), fd_(fd) {}

UdpAquaLink::~UdpAquaLink() { close(fd_); }

absl::Status UdpAquaLink::Send(const AquaCommand& command) {
  for (const double value : {command.roll, command.pitch, command.yaw,
                             command.heave, command.speed}) {
    if (!std::isfinite(value)) {
      return absl::InvalidArgumentError(
          absl::StrCat("UDP link to ", address_, ": command ", command.sequence,
                       " has a non-finite control"));
    }
  }
  const std::string datagram = AquaCommandJson(command);
  const ssize_t sent = send(fd_, datagram.data(), datagram.size(), 0);
  if (sent < 0) {
    const int error = errno;
    return absl::UnavailableError(
        absl::StrCat("UDP link to ", address_, ": sending command ",
                     command.sequence, ": ", ErrnoText(error)));
  }
  if (static_cast<size_t>(sent) != datagram.size()) {
    // A datagram goes whole or not at all; this would be a kernel surprise.
    return absl::InternalError(
        absl::StrCat("UDP link to ", address_, ": sent ", sent, " of ",
                     datagram.size(), " bytes of command ", command.sequence));
  }
  return absl::OkStatus();
}

}  // namespace diverlink::pilot
