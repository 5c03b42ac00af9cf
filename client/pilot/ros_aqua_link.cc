// SPDX-License-Identifier: Apache-2.0
//
// RosAquaLink: roscpp set-up (once per process), the master check, and the
// AquaCommand to geometry_msgs/TwistStamped mapping documented in the header.

#include "client/pilot/ros_aqua_link.h"

#include <cmath>
#include <cstdint>
#include <memory>
#include <string>
#include <utility>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/time/time.h"
#include "boost/make_shared.hpp"
#include "geometry_msgs/TwistStamped.h"
#include "ros/ros.h"

namespace diverlink::pilot {
namespace {

// How long roscpp's own calls to the master (registering the publisher, and
// ros::start's parameter reads) may retry before giving up. roscpp's default
// is forever, which would hang Create if the master vanished just after the
// check.
constexpr double kMasterRetrySeconds = 2.0;

// ros::Time is unsigned 32-bit seconds and nanoseconds since 1970.
constexpr int64_t kNanosPerSecond = 1000000000;
constexpr int64_t kLastStampableNanos =
    (int64_t{1} << 32) * kNanosPerSecond - 1;

}  // namespace

struct RosAquaLink::Impl {
  ros::NodeHandle node;
  ros::Publisher publisher;
  std::string topic;
};

absl::StatusOr<std::unique_ptr<RosAquaLink>> RosAquaLink::Create(
    const std::string& topic, const std::string& node_name) {
  std::string error;
  if (topic.empty() || !ros::names::validate(topic, error)) {
    return absl::InvalidArgumentError(
        absl::StrCat("ROS topic \"", topic, "\" is not a valid graph name",
                     error.empty() ? "" : ": ", error));
  }
  // A node name is a base name: ros::init would throw for "a/b" or "~a".
  if (node_name.empty() || node_name.find_first_of("/~") != std::string::npos ||
      !ros::names::validate(node_name, error)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "ROS node name \"", node_name, "\" is not a valid base name",
        error.empty() ? "" : ": ", error));
  }

  if (!ros::isInitialized()) {
    try {
      // No argv: the pilot's flags are its own, not ROS remappings. Without a
      // "__master" remapping roscpp reads ROS_MASTER_URI.
      ros::init(ros::M_string(), node_name, ros::init_options::NoSigintHandler);
    } catch (const ros::Exception& e) {
      return absl::InvalidArgumentError(absl::StrCat(
          "ROS init as node \"", node_name, "\" failed: ", e.what()));
    }
    ros::master::setRetryTimeout(ros::WallDuration(kMasterRetrySeconds));
  } else if (const std::string& name = ros::this_node::getName();
             !absl::EndsWith(name, "/" + node_name)) {
    return absl::FailedPreconditionError(
        absl::StrCat("ROS already runs in this process as node ", name,
                     " (ros::init runs once per process); cannot advertise ",
                     topic, " as node \"", node_name, "\""));
  }

  // check() makes one call and does not wait, unlike roscpp's other master
  // calls.
  if (!ros::master::check()) {
    return absl::UnavailableError(absl::StrCat(
        "no ROS master answers at ", ros::master::getURI(),
        " (ROS_MASTER_URI); start roscore there, or point ROS_MASTER_URI at "
        "the robot's master, before advertising ",
        topic));
  }

  // Starting ROS explicitly, rather than through the first NodeHandle, means
  // destroying the last link does not shut ROS down: roscpp does not support
  // starting again after a shutdown, and a pilot may re-create its link.
  // roscpp's own atexit handler shuts ROS down when the process exits.
  ros::start();

  auto impl = std::make_unique<Impl>();
  ros::AdvertiseOptions options;
  options.init<geometry_msgs::TwistStamped>(topic, /*_queue_size=*/1);
  // roscpp overwrites header.seq of every message it serializes (that is,
  // for other processes) with its own per-publisher count from 0 unless the
  // publication is declared header-less. The count would differ from
  // AquaCommand::sequence (and from what in-process subscribers see), so
  // keep ours: the serialized bytes are unchanged otherwise.
  options.has_header = false;
  try {
    impl->publisher = impl->node.advertise(options);
  } catch (const ros::Exception& e) {
    return absl::InvalidArgumentError(
        absl::StrCat("cannot advertise ROS topic ", topic, ": ", e.what()));
  }
  if (!impl->publisher) {
    // roscpp refuses a topic already advertised here with another type.
    return absl::FailedPreconditionError(absl::StrCat(
        "cannot advertise ROS topic ", topic, " as geometry_msgs/TwistStamped",
        " (already advertised with another type?)"));
  }
  impl->topic = impl->publisher.getTopic();
  return std::unique_ptr<RosAquaLink>(new RosAquaLink(std::move(impl)));
}

RosAquaLink::RosAquaLink(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

RosAquaLink::~RosAquaLink() { impl_->publisher.shutdown(); }

absl::Status RosAquaLink::Send(const AquaCommand& command) {
  for (const double value : {command.roll, command.pitch, command.yaw,
                             command.heave, command.speed}) {
    if (!std::isfinite(value)) {
      return absl::InvalidArgumentError(
          absl::StrCat("ROS topic ", impl_->topic, ": command ",
                       command.sequence, " has a non-finite control"));
    }
  }
  const int64_t nanos = absl::ToUnixNanos(command.time);
  if (nanos < 0 || nanos > kLastStampableNanos) {
    return absl::InvalidArgumentError(absl::StrCat(
        "ROS topic ", impl_->topic, ": command ", command.sequence, " time ",
        absl::FormatTime(command.time), " is outside ROS time (1970 to 2106)"));
  }
  if (!ros::ok()) {
    return absl::UnavailableError(absl::StrCat("ROS topic ", impl_->topic,
                                               ": ROS has shut down; command ",
                                               command.sequence, " not sent"));
  }

  // A fresh shared message per publish: in-process subscribers receive this
  // very object, uncopied, so it must not change after publish().
  auto message = boost::make_shared<geometry_msgs::TwistStamped>();
  message->header.seq = static_cast<uint32_t>(command.sequence);
  message->header.stamp =
      ros::Time(static_cast<uint32_t>(nanos / kNanosPerSecond),
                static_cast<uint32_t>(nanos % kNanosPerSecond));
  message->header.frame_id = kRosAquaFrameId;
  message->twist.linear.x = command.speed;
  message->twist.linear.y = 0;
  message->twist.linear.z = command.heave;
  message->twist.angular.x = command.roll;
  message->twist.angular.y = -command.pitch;
  message->twist.angular.z = -command.yaw;
  impl_->publisher.publish(message);
  return absl::OkStatus();
}

uint32_t RosAquaLink::NumSubscribers() const {
  return impl_->publisher.getNumSubscribers();
}

const std::string& RosAquaLink::topic() const { return impl_->topic; }

}  // namespace diverlink::pilot
