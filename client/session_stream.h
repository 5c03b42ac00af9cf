// SPDX-License-Identifier: Apache-2.0
//
// The client side of one StreamSession call: opens a session and sends
// frames, each answered by exactly one result in order. Used by the scripted
// demo, the tests and the benchmarks, and by the pilot to come.
//
// Not thread-safe, except that one thread may Write while another Reads.

#ifndef DIVERLINK_CLIENT_SESSION_STREAM_H_
#define DIVERLINK_CLIENT_SESSION_STREAM_H_

#include <memory>

#include "absl/status/statusor.h"
#include "diverlink/v1/diverlink.grpc.pb.h"
#include "grpcpp/grpcpp.h"

namespace diverlink::client {

class SessionStream {
 public:
  // Starts a stream on `stub` and sends `open`. Returns the stream once the
  // server answered `opened`, or the server's error (ALREADY_EXISTS,
  // RESOURCE_EXHAUSTED, ...). `deadline` bounds the whole stream.
  static absl::StatusOr<std::unique_ptr<SessionStream>> Open(
      v1::DiverLink::Stub& stub, const v1::OpenSession& open,
      absl::Duration deadline = absl::InfiniteDuration());
  // Open in two steps, so that another thread may Cancel a stream whose
  // server does not answer: Start begins the call and AwaitOpened sends
  // `open` and waits for `opened`, returning what Open would.
  static std::unique_ptr<SessionStream> Start(
      v1::DiverLink::Stub& stub, const v1::OpenSession& open,
      absl::Duration deadline = absl::InfiniteDuration());
  absl::Status AwaitOpened();

  SessionStream(const SessionStream&) = delete;
  SessionStream& operator=(const SessionStream&) = delete;
  // Ends the stream as Finish() does.
  ~SessionStream();

  const v1::SessionOpened& opened() const { return opened_; }

  // Sends one frame and waits for its result.
  absl::StatusOr<v1::FrameResult> Send(const v1::Frame& frame);

  // Pipelined use: Write frames and Read results separately. Both return
  // false once the stream is broken (Read also when the server sends
  // anything but a result); Finish() then says why.
  bool Write(const v1::Frame& frame);
  bool Read(v1::FrameResult& result);

  // Half-closes, drains unread results and returns the stream's status
  // (the same status on later calls).
  absl::Status Finish();

  // Ends the stream abruptly, as a dropped link would.
  void Cancel() { context_.TryCancel(); }

 private:
  SessionStream() = default;

  grpc::ClientContext context_;
  std::unique_ptr<grpc::ClientReaderWriter<v1::StreamSessionRequest,
                                           v1::StreamSessionResponse>>
      stream_;
  v1::SessionOpened opened_;
  v1::StreamSessionRequest request_;
  v1::StreamSessionResponse response_;
  bool finished_ = false;
  absl::Status final_status_;
  absl::Status protocol_error_;  // Set when Read got a non-result message.
};

// The Status of a gRPC call, as an absl::Status.
absl::Status FromGrpc(const grpc::Status& status);

// The metadata header a front proxy routes on (deploy/k8s/envoy.yaml hashes
// it), so that every call about one session reaches the replica holding
// its decoder state.
inline constexpr char kSessionIdHeader[] = "diverlink-session-id";

// Adds kSessionIdHeader to a call about session `session_id` (nothing for
// an empty id: the server will name the session).
void RouteToSession(grpc::ClientContext& context,
                    const std::string& session_id);

}  // namespace diverlink::client

#endif  // DIVERLINK_CLIENT_SESSION_STREAM_H_
