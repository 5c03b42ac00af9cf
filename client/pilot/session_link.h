// SPDX-License-Identifier: Apache-2.0
//
// The pilot's session with diverlinkd, kept up across dropped links: a
// broken stream is reopened under the same session id (taking it over from
// a half-open one), so the server resumes the decoder where it was. Retries
// back off exponentially; while the link is down Send fails fast, and a
// result that does not come in time drops the stream, so the camera loop
// never stalls for long (and the controller's watchdog hovers).
//
// Not thread-safe. (A thread of its own cancels an overdue open, send or
// close.)

#ifndef DIVERLINK_CLIENT_PILOT_SESSION_LINK_H_
#define DIVERLINK_CLIENT_PILOT_SESSION_LINK_H_

#include <functional>
#include <memory>
#include <string>
#include <thread>

#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "client/connection.h"
#include "client/pilot/pilot_config.pb.h"
#include "client/session_stream.h"
#include "common/mutex.h"
#include "diverlink/v1/diverlink.grpc.pb.h"

namespace diverlink::pilot {

struct ReconnectPolicy {
  absl::Duration initial = absl::Milliseconds(200);
  absl::Duration max = absl::Seconds(5);
  // How long one attempt to open the stream may take: connecting, and the
  // server's answer to the open.
  absl::Duration open_timeout = absl::Seconds(2);
  // How long a frame's result may take before the stream counts as dead
  // and is cancelled: a server that hangs, or a connection gone half-open,
  // otherwise blocks the send until TCP gives up, minutes later.
  absl::Duration result_timeout = absl::Seconds(5);
};

// Channel arguments that hold gRPC's own reconnect backoff to `policy`'s
// bounds. Left at gRPC's defaults, a channel whose server was down for a
// few minutes backs off up to 120 s by itself, and the robot hovered that
// long after the server came back, whatever reconnect_max said.
grpc::ChannelArguments ChannelArgumentsFor(const ReconnectPolicy& policy);

class SessionLink {
 public:
  // Told of each (re)opened session and of each drop, for the log; and of
  // a failed attempt to open whose error differs from the last attempt's
  // (an unreachable server, a refused token, a session another stream
  // holds), so that the operator hears why the robot hovers without a line
  // per retry.
  using OpenedCallback = std::function<void(const v1::SessionOpened&)>;
  using DroppedCallback = std::function<void(const absl::Status&)>;
  using FailedCallback = std::function<void(const absl::Status&)>;

  SessionLink(std::shared_ptr<grpc::Channel> channel, v1::OpenSession open,
              const ReconnectPolicy& policy, OpenedCallback on_opened,
              DroppedCallback on_dropped, FailedCallback on_failed = nullptr);
  SessionLink(const SessionLink&) = delete;
  SessionLink& operator=(const SessionLink&) = delete;
  // Closes the stream as Close does.
  ~SessionLink();

  // Sends one frame and returns its result. UNAVAILABLE (at once) while the
  // link is down and the next retry is not due; the error of the attempt
  // when a retry fails; DEADLINE_EXCEEDED when the result took longer than
  // the policy's result_timeout; a broken or overdue stream is reported
  // and dropped. A frame result's own non-OK status (a bad frame) is a
  // result, not an error.
  absl::StatusOr<v1::FrameResult> Send(const v1::Frame& frame);

  bool connected() const { return stream_ != nullptr; }
  // The session id the server uses (the configured one, or the one it
  // chose); empty before the first open.
  const std::string& session_id() const { return open_.session_id(); }
  int reconnects() const { return opens_ > 0 ? opens_ - 1 : 0; }

  // Ends the stream cleanly (the session stays on the server until its TTL);
  // a server that does not answer within the result timeout has it
  // cancelled (DEADLINE_EXCEEDED).
  absl::Status Close();

 private:
  absl::Status Connect();
  // Starts a stream and waits for the server's `opened`, for at most the
  // policy's open_timeout.
  absl::StatusOr<std::unique_ptr<client::SessionStream>> OpenStream();

  // The stall watch: a call on a stream that may block (the open, a frame,
  // the close) is bracketed by Arm and Disarm, and the watch's thread
  // cancels the stream when `timeout` passes in between. Disarm returns
  // whether it did.
  void Arm(client::SessionStream* stream, absl::Duration timeout);
  bool Disarm();
  void WatchForStalls();

  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::DiverLink::Stub> stub_;
  v1::OpenSession open_;
  ReconnectPolicy policy_;
  OpenedCallback on_opened_;
  DroppedCallback on_dropped_;
  FailedCallback on_failed_;
  // The last failed attempt's error; empty after an open.
  std::string last_failure_;
  std::unique_ptr<client::SessionStream> stream_;
  absl::Duration backoff_;
  absl::Time next_attempt_ = absl::InfinitePast();
  int opens_ = 0;

  // Between the calls and the stall watch.
  Mutex mu_;
  // The stream a call waits on (null: none) and when the call is overdue,
  // on MonotonicNow()'s clock; arms_ counts Arm calls, so that the watch
  // notices a re-arm on the same stream.
  client::SessionStream* watched_ ABSL_GUARDED_BY(mu_) = nullptr;
  absl::Time watch_deadline_ ABSL_GUARDED_BY(mu_);
  uint64_t arms_ ABSL_GUARDED_BY(mu_) = 0;
  bool cancelled_ ABSL_GUARDED_BY(mu_) = false;
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;
  std::thread stall_watch_;
};

// The session `config` asks for: its id, robot and camera, the pipelines
// and decoder settings.
v1::OpenSession OpenRequestFor(const PilotConfig& config);

// How to reach `server` (address, TLS, token), before any flags.
client::ConnectionOptions ConnectionFor(const ServerLink& server);

}  // namespace diverlink::pilot

#endif  // DIVERLINK_CLIENT_PILOT_SESSION_LINK_H_
