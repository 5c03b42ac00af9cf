// SPDX-License-Identifier: Apache-2.0
//
// An AquaLink that sends each command as one UDP datagram of JSON to a
// bridge on the robot (docs/aqua-link.md gives the schema). UDP suits a
// control stream: a lost datagram is superseded by the next tick's, and a
// sender never waits for a slow or absent receiver.

#ifndef DIVERLINK_CLIENT_PILOT_UDP_AQUA_LINK_H_
#define DIVERLINK_CLIENT_PILOT_UDP_AQUA_LINK_H_

#include <memory>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "client/pilot/aqua_link.h"

namespace diverlink::pilot {

// The datagram for `command`: one JSON object on one line, ending in "\n":
//   {"roll":R,"pitch":P,"yaw":Y,"heave":H,"speed":S,"timestamp":T,"sequence":N}
// R, P, Y, H and S are printed with six decimals; T is Unix time in seconds
// with six decimals (microseconds); N is the command's sequence number.
// Numbers never depend on the C locale. A non-finite control is written as
// null, since JSON has no NaN or infinity (UdpAquaLink::Send refuses such a
// command rather than sending it).
std::string AquaCommandJson(const AquaCommand& command);

// Sends commands over UDP/IPv4 to one address. Values are sent as given:
// clamping to [-1, 1] is the controller's job, and a faithful wire keeps
// what the robot received identical to what the pilot logged.
class UdpAquaLink : public AquaLink {
 public:
  // `address` is "host:port": a dotted IPv4 address or a name that resolves
  // to one (resolved once, here), and a port in 1..65535. INVALID_ARGUMENT
  // names the address when it is malformed or its host does not resolve;
  // UNAVAILABLE when the resolver failed only for now.
  static absl::StatusOr<std::unique_ptr<UdpAquaLink>> Create(
      const std::string& address);

  ~UdpAquaLink() override;
  UdpAquaLink(const UdpAquaLink&) = delete;
  UdpAquaLink& operator=(const UdpAquaLink&) = delete;

  // Sends one datagram and never blocks: a full socket buffer is reported as
  // UNAVAILABLE, as is any other send error (with the address and errno
  // text). Because the socket is connected, an earlier datagram's ICMP "port
  // unreachable" (no bridge listening) surfaces as UNAVAILABLE "Connection
  // refused" on a later Send. INVALID_ARGUMENT for a non-finite control.
  absl::Status Send(const AquaCommand& command) override;

  // The address as given to Create, for logs.
  const std::string& address() const { return address_; }

 private:
  UdpAquaLink(std::string address, int fd);

  std::string address_;
  int fd_;
};

}  // namespace diverlink::pilot

#endif  // DIVERLINK_CLIENT_PILOT_UDP_AQUA_LINK_H_
