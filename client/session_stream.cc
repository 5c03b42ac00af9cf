// SPDX-License-Identifier: Apache-2.0

#include "client/session_stream.h"

#include <chrono>
#include <string>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"

namespace diverlink::client {

absl::Status FromGrpc(const grpc::Status& status) {
  return absl::Status(static_cast<absl::StatusCode>(status.error_code()),
                      status.error_message());
}

void RouteToSession(grpc::ClientContext& context,
                    const std::string& session_id) {
  if (!session_id.empty()) context.AddMetadata(kSessionIdHeader, session_id);
}

absl::StatusOr<std::unique_ptr<SessionStream>> SessionStream::Open(
    v1::DiverLink::Stub& stub, const v1::OpenSession& open,
    absl::Duration deadline) {
  std::unique_ptr<SessionStream> s = Start(stub, open, deadline);
  if (absl::Status status = s->AwaitOpened(); !status.ok()) return status;
  return s;
}

std::unique_ptr<SessionStream> SessionStream::Start(v1::DiverLink::Stub& stub,
                                                    const v1::OpenSession& open,
                                                    absl::Duration deadline) {
  std::unique_ptr<SessionStream> s(new SessionStream());
  if (deadline != absl::InfiniteDuration()) {
    s->context_.set_deadline(absl::ToChronoTime(absl::Now() + deadline));
  }
  RouteToSession(s->context_, open.session_id());
  s->stream_ = stub.StreamSession(&s->context_);
  *s->request_.mutable_open() = open;
  return s;
}

absl::Status SessionStream::AwaitOpened() {
  if (!stream_->Write(request_) || !stream_->Read(&response_)) {
    absl::Status status = Finish();
    return status.ok() ? absl::UnavailableError(
                             "stream closed before the session opened")
                       : status;
  }
  if (!response_.has_opened()) {
    return absl::InternalError("the server's first message was not `opened`");
  }
  opened_ = response_.opened();
  return absl::OkStatus();
}

SessionStream::~SessionStream() { Finish().IgnoreError(); }

bool SessionStream::Write(const v1::Frame& frame) {
  *request_.mutable_frame() = frame;
  return stream_->Write(request_);
}

bool SessionStream::Read(v1::FrameResult& result) {
  if (!stream_->Read(&response_)) return false;
  if (!response_.has_result()) {
    protocol_error_ = absl::InternalError(
        "the server sent a message other than a frame result");
    context_.TryCancel();
    return false;
  }
  result.Swap(response_.mutable_result());
  return true;
}

absl::StatusOr<v1::FrameResult> SessionStream::Send(const v1::Frame& frame) {
  v1::FrameResult result;
  if (!Write(frame) || !Read(result)) {
    absl::Status status = Finish();
    return status.ok() ? absl::UnavailableError("the server ended the stream")
                       : status;
  }
  return result;
}

absl::Status SessionStream::Finish() {
  if (finished_) return final_status_;
  finished_ = true;
  stream_->WritesDone();
  while (stream_->Read(&response_)) {
  }
  final_status_ = FromGrpc(stream_->Finish());
  if (!protocol_error_.ok()) final_status_ = protocol_error_;
  return final_status_;
}

}  // namespace diverlink::client
