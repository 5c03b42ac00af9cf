// SPDX-License-Identifier: Apache-2.0
//
// An AquaLink that publishes each command as a geometry_msgs/TwistStamped on
// a ROS 1 topic, for a robot whose driver is a ROS node. Built only with the
// DIVERLINK_WITH_ROS CMake option (client/pilot/ros.cmake), which defines
// DIVERLINK_HAVE_ROS=1 for users of the library. ROS headers stay out of
// this header, so the pilot compiles without their include paths.

#ifndef DIVERLINK_CLIENT_PILOT_ROS_AQUA_LINK_H_
#define DIVERLINK_CLIENT_PILOT_ROS_AQUA_LINK_H_

#include <cstdint>
#include <memory>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "client/pilot/aqua_link.h"

namespace diverlink::pilot {

// The frame that the twist is expressed in: the robot's body (REP 105).
inline constexpr char kRosAquaFrameId[] = "base_link";

// The message, in ROS's body frame (REP 103: x forward, y left, z up, and
// rotations positive counter-clockwise about each axis by the right-hand
// rule). The twist carries the normalised controls, not SI rates: the
// driver scales them by the robot's limits, as Aqua does.
//
//   header.seq      = sequence (its low 32 bits)
//   header.stamp    = time
//   header.frame_id = "base_link"
//   twist.linear.x  =  speed  (forward)
//   twist.linear.y  =  0      (Aqua has no sway control)
//   twist.linear.z  =  heave  (up)
//   twist.angular.x =  roll   (+x lowers the right side, as roll > 0 does)
//   twist.angular.y = -pitch  (+y, about the left axis, lowers the nose;
//                              pitch > 0 raises it)
//   twist.angular.z = -yaw    (+z turns left seen from above; yaw > 0 turns
//                              right)
//
// ROS allows one node per process and ros::init once, so the first Create
// names the node for the process's life (later ones must give the same
// name); ROS is never shut down by a link, and its own SIGINT handler is
// off, so the pilot keeps its signal handling.
class RosAquaLink : public AquaLink {
 public:
  // Initialises ROS on first use as `node_name`, checks that the master at
  // ROS_MASTER_URI answers (UNAVAILABLE naming the URI when none does; Create
  // may be called again once it is up), and advertises `topic` (resolved in
  // the node's namespace). INVALID_ARGUMENT for an invalid topic or node
  // name; FAILED_PRECONDITION when ROS already runs under another node name.
  static absl::StatusOr<std::unique_ptr<RosAquaLink>> Create(
      const std::string& topic, const std::string& node_name);

  ~RosAquaLink() override;
  RosAquaLink(const RosAquaLink&) = delete;
  RosAquaLink& operator=(const RosAquaLink&) = delete;

  // Publishes one message; never blocks (roscpp's own threads write to
  // subscribers). The outgoing queue holds one message per subscriber: a
  // newer command replaces one not yet written, since a stale command is
  // worth nothing to the robot. INVALID_ARGUMENT for a non-finite control or
  // a time ROS cannot stamp (before 1970, after 2106); UNAVAILABLE once ROS
  // has shut down. A message with no subscriber is dropped, not queued.
  absl::Status Send(const AquaCommand& command) override;

  // Subscribers connected now (in-process ones too), e.g. to log whether
  // the driver is listening, or for a test to wait for its subscriber.
  uint32_t NumSubscribers() const;

  // The resolved topic, e.g. "/aqua/command".
  const std::string& topic() const;

 private:
  struct Impl;
  explicit RosAquaLink(std::unique_ptr<Impl> impl);

  std::unique_ptr<Impl> impl_;
};

}  // namespace diverlink::pilot

#endif  // DIVERLINK_CLIENT_PILOT_ROS_AQUA_LINK_H_
