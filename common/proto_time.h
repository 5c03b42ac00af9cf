// SPDX-License-Identifier: Apache-2.0
//
// absl::Time and absl::Duration to and from protobuf's Timestamp and
// Duration, for every module that reads or writes the API's times.
// Free functions, thread-safe.

#ifndef DIVERLINK_COMMON_PROTO_TIME_H_
#define DIVERLINK_COMMON_PROTO_TIME_H_

#include "absl/time/time.h"
#include "google/protobuf/duration.pb.h"
#include "google/protobuf/timestamp.pb.h"

namespace diverlink {

absl::Time FromProto(const google::protobuf::Timestamp& t);
absl::Duration FromProto(const google::protobuf::Duration& d);
// Timestamps before 1970 keep nanos in [0, 1e9) as protobuf requires.
void ToProto(absl::Time t, google::protobuf::Timestamp& out);
void ToProto(absl::Duration d, google::protobuf::Duration& out);

}  // namespace diverlink

#endif  // DIVERLINK_COMMON_PROTO_TIME_H_
