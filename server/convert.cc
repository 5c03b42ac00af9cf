// SPDX-License-Identifier: Apache-2.0

#include "server/convert.h"

#include <string>

#include "absl/strings/str_cat.h"

namespace diverlink::server {

absl::StatusOr<std::optional<fsm::GesturePair>> ToObservation(
    const v1::GestureToken& token) {
  const v1::Gesture sides[2] = {token.left(), token.right()};
  for (int i = 0; i < 2; ++i) {
    if (!v1::Gesture_IsValid(sides[i])) {
      return absl::InvalidArgumentError(
          absl::StrCat("client_token.", i == 0 ? "left" : "right",
                       ": unknown gesture ", static_cast<int>(sides[i]),
                       " (valid: 0-", static_cast<int>(v1::Gesture_MAX), ")"));
    }
  }
  if (token.left() == v1::GESTURE_UNSPECIFIED ||
      token.right() == v1::GESTURE_UNSPECIFIED) {
    return std::nullopt;
  }
  // API values are class id + 1 (GESTURE_UNSPECIFIED is 0).
  return fsm::GesturePair{static_cast<fsm::Gesture>(token.left() - 1),
                          static_cast<fsm::Gesture>(token.right() - 1)};
}

v1::Gesture ToProto(fsm::Gesture g) {
  return static_cast<v1::Gesture>(static_cast<int>(g) + 1);
}

void ToProto(const fsm::Grammar& grammar, int token,
             v1::InstructionToken& out) {
  const fsm::Grammar::Token& t = grammar.token(token);
  out.set_name(t.name);
  out.set_value(t.value);
}

void ToProto(const fsm::Instruction& in, const fsm::Grammar& grammar,
             uint64_t sequence, v1::Instruction& out) {
  out.set_instruction_id(in.id);
  out.set_kind(in.kind);
  for (const fsm::Clause& c : in.clauses) {
    v1::Clause* clause = out.add_clauses();
    clause->set_task(c.task);
    if (c.program != fsm::Grammar::kNone) clause->set_program(c.program);
    if (c.parameter != fsm::Grammar::kNone) clause->set_parameter(c.parameter);
    clause->set_action(c.action);
    if (c.duration) ToProto(*c.duration, *clause->mutable_duration());
  }
  out.set_text(in.Text());
  for (int token : in.tokens) ToProto(grammar, token, *out.add_tokens());
  ToProto(in.complete_time, *out.mutable_complete_time());
  out.set_sequence(sequence);
}

absl::StatusOr<perception::EncodedImage> ToEncodedImage(
    const v1::Image& image) {
  perception::EncodedImage out;
  switch (image.encoding()) {
    case v1::Image::JPEG:
      out.encoding = perception::ImageEncoding::kJpeg;
      break;
    case v1::Image::PNG:
      out.encoding = perception::ImageEncoding::kPng;
      break;
    case v1::Image::BGR8:
      out.encoding = perception::ImageEncoding::kBgr8;
      break;
    case v1::Image::GRAY8:
      out.encoding = perception::ImageEncoding::kGray8;
      break;
    default:
      return absl::InvalidArgumentError(
          absl::StrCat("image.encoding: ", static_cast<int>(image.encoding()),
                       " is not JPEG, PNG, BGR8 or GRAY8"));
  }
  out.data = std::string_view(image.data());
  out.width = static_cast<int>(image.width());
  out.height = static_cast<int>(image.height());
  out.stride = static_cast<int>(image.stride());
  return out;
}

grpc::Status ToGrpc(const absl::Status& status) {
  return grpc::Status(static_cast<grpc::StatusCode>(status.code()),
                      std::string(status.message()));
}

void ToProto(const perception::DetectedMarker& marker,
             const perception::MarkerCard& card, v1::MarkerDetection& out) {
  out.set_marker_id(marker.id);
  out.set_label(card.label());
  for (const cv::Point2f& p : marker.corners) {
    v1::Point2* corner = out.add_corners();
    corner->set_x(p.x);
    corner->set_y(p.y);
  }
  auto set = [](const cv::Vec3d& v, v1::Vector3& to) {
    to.set_x(v[0]);
    to.set_y(v[1]);
    to.set_z(v[2]);
  };
  if (marker.position_m) set(*marker.position_m, *out.mutable_position_m());
  if (marker.rotation) set(*marker.rotation, *out.mutable_rotation());
}

std::optional<perception::CameraIntrinsics> IntrinsicsOf(
    const v1::CameraInfo& camera) {
  if (!(camera.fx() > 0 && camera.fy() > 0 && camera.cx() > 0 &&
        camera.cy() > 0)) {
    return std::nullopt;
  }
  return perception::CameraIntrinsics{camera.fx(), camera.fy(), camera.cx(),
                                      camera.cy()};
}

}  // namespace diverlink::server
