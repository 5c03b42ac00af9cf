// SPDX-License-Identifier: Apache-2.0
//
// Conversions between the API messages (diverlink.v1) and the domain types
// of fsm/ and perception/, which know nothing of protobuf's API types.

#ifndef DIVERLINK_SERVER_CONVERT_H_
#define DIVERLINK_SERVER_CONVERT_H_

#include <optional>

#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "common/proto_time.h"
#include "diverlink/v1/diverlink.pb.h"
#include "fsm/decoder.h"
#include "google/protobuf/duration.pb.h"
#include "google/protobuf/timestamp.pb.h"
#include "grpcpp/support/status.h"
#include "perception/image_decoder.h"
#include "perception/markers.h"

namespace diverlink::server {

// Times (common/proto_time.h), beside this file's overloads.
using ::diverlink::FromProto;
using ::diverlink::ToProto;

// The decoder's observation for a client token: nullopt when a hand is
// unseen (GESTURE_UNSPECIFIED). INVALID_ARGUMENT for a value outside the
// Gesture enum.
absl::StatusOr<std::optional<fsm::GesturePair>> ToObservation(
    const v1::GestureToken& token);
v1::Gesture ToProto(fsm::Gesture g);

void ToProto(const fsm::Grammar& grammar, int token, v1::InstructionToken& out);
void ToProto(const fsm::Instruction& in, const fsm::Grammar& grammar,
             uint64_t sequence, v1::Instruction& out);

// The image as perception's view over the message bytes (no copy).
// INVALID_ARGUMENT for an unknown encoding.
absl::StatusOr<perception::EncodedImage> ToEncodedImage(const v1::Image& image);

grpc::Status ToGrpc(const absl::Status& status);

// A marker the session's card reader saw, with its card's label.
void ToProto(const perception::DetectedMarker& marker,
             const perception::MarkerCard& card, v1::MarkerDetection& out);

// The camera's pinhole intrinsics, when the robot gave all four.
std::optional<perception::CameraIntrinsics> IntrinsicsOf(
    const v1::CameraInfo& camera);

}  // namespace diverlink::server

#endif  // DIVERLINK_SERVER_CONVERT_H_
