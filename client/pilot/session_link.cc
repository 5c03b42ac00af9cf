// SPDX-License-Identifier: Apache-2.0

#include "client/pilot/session_link.h"

#include <algorithm>
#include <cstdint>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "common/clock.h"

namespace diverlink::pilot {

grpc::ChannelArguments ChannelArgumentsFor(const ReconnectPolicy& policy) {
  auto ms = [](absl::Duration d) {
    return static_cast<int>(
        std::clamp<int64_t>(absl::ToInt64Milliseconds(d), 1, INT32_MAX));
  };
  grpc::ChannelArguments arguments;
  arguments.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, ms(policy.initial));
  arguments.SetInt(GRPC_ARG_MIN_RECONNECT_BACKOFF_MS, ms(policy.initial));
  arguments.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, ms(policy.max));
  return arguments;
}

SessionLink::SessionLink(std::shared_ptr<grpc::Channel> channel,
                         v1::OpenSession open, const ReconnectPolicy& policy,
                         OpenedCallback on_opened, DroppedCallback on_dropped,
                         FailedCallback on_failed)
    : channel_(channel),
      stub_(v1::DiverLink::NewStub(channel)),
      open_(std::move(open)),
      policy_(policy),
      on_opened_(std::move(on_opened)),
      on_dropped_(std::move(on_dropped)),
      on_failed_(std::move(on_failed)),
      backoff_(policy.initial),
      stall_watch_([this] { WatchForStalls(); }) {}

SessionLink::~SessionLink() {
  // While the watch still runs: a stream's own destructor would wait for
  // the server without a bound.
  Close().IgnoreError();
  {
    MutexLock lock(&mu_);
    stopping_ = true;
  }
  stall_watch_.join();
}

void SessionLink::Arm(client::SessionStream* stream, absl::Duration timeout) {
  MutexLock lock(&mu_);
  watched_ = stream;
  watch_deadline_ = MonotonicNow() + timeout;
  cancelled_ = false;
  ++arms_;
}

bool SessionLink::Disarm() {
  MutexLock lock(&mu_);
  watched_ = nullptr;
  return cancelled_;
}

void SessionLink::WatchForStalls() {
  MutexLock lock(&mu_);
  while (!stopping_) {
    if (watched_ == nullptr) {
      mu_.Await([this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
        return stopping_ || watched_ != nullptr;
      });
      continue;
    }
    const absl::Duration left = watch_deadline_ - MonotonicNow();
    if (left <= absl::ZeroDuration()) {
      // Thread-safe against the call blocked on it, which then fails.
      watched_->Cancel();
      cancelled_ = true;
      watched_ = nullptr;
      continue;
    }
    const uint64_t arm = arms_;
    mu_.AwaitWithTimeout(
        [this, arm]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
          return stopping_ || watched_ == nullptr || arms_ != arm;
        },
        left);
  }
}

absl::StatusOr<std::unique_ptr<client::SessionStream>>
SessionLink::OpenStream() {
  std::unique_ptr<client::SessionStream> stream =
      client::SessionStream::Start(*stub_, open_);
  Arm(stream.get(), policy_.open_timeout);
  absl::Status opened = stream->AwaitOpened();
  if (Disarm()) {
    opened = absl::DeadlineExceededError(
        absl::StrCat("diverlinkd did not answer the open within ",
                     absl::FormatDuration(policy_.open_timeout)));
  }
  if (!opened.ok()) return opened;
  return stream;
}

absl::Status SessionLink::Connect() {
  // Retries are paced by the clock that does not step; gRPC's deadlines
  // are wall-clock time points.
  const absl::Time now = MonotonicNow();
  if (now < next_attempt_) {
    return absl::UnavailableError(
        absl::StrCat("link to diverlinkd down; next attempt in ",
                     absl::FormatDuration(absl::Trunc(next_attempt_ - now,
                                                      absl::Milliseconds(1)))));
  }
  // A stream that lost its link may still look attached to the server:
  // take the session over rather than be refused.
  open_.set_take_over(opens_ > 0);
  absl::StatusOr<std::unique_ptr<client::SessionStream>> stream =
      absl::UnavailableError(
          absl::StrCat("cannot reach diverlinkd within ",
                       absl::FormatDuration(policy_.open_timeout)));
  if (channel_->WaitForConnected(
          absl::ToChronoTime(absl::Now() + policy_.open_timeout))) {
    stream = OpenStream();
  }
  if (!stream.ok()) {
    next_attempt_ = now + backoff_;
    backoff_ = std::min(backoff_ * 2, policy_.max);
    if (std::string failure = stream.status().ToString();
        failure != last_failure_) {
      last_failure_ = std::move(failure);
      if (on_failed_) on_failed_(stream.status());
    }
    return stream.status();
  }
  last_failure_.clear();
  stream_ = std::move(*stream);
  open_.set_session_id(stream_->opened().session().session_id());
  backoff_ = policy_.initial;
  ++opens_;
  if (on_opened_) on_opened_(stream_->opened());
  return absl::OkStatus();
}

absl::StatusOr<v1::FrameResult> SessionLink::Send(const v1::Frame& frame) {
  if (!stream_) {
    if (absl::Status s = Connect(); !s.ok()) return s;
  }
  Arm(stream_.get(), policy_.result_timeout);
  absl::StatusOr<v1::FrameResult> result = stream_->Send(frame);
  // A result that beat the cancel by a hair is dropped with the stream:
  // the stream is cancelled either way.
  if (Disarm()) {
    result = absl::DeadlineExceededError(
        absl::StrCat("no result from diverlinkd within ",
                     absl::FormatDuration(policy_.result_timeout),
                     "; the stream was cancelled"));
  }
  if (!result.ok()) {
    stream_.reset();
    next_attempt_ = MonotonicNow() + backoff_;
    if (on_dropped_) on_dropped_(result.status());
  }
  return result;
}

absl::Status SessionLink::Close() {
  if (!stream_) return absl::OkStatus();
  Arm(stream_.get(), policy_.result_timeout);
  absl::Status s = stream_->Finish();
  if (Disarm()) {
    s = absl::DeadlineExceededError(absl::StrCat(
        "diverlinkd did not end the stream within ",
        absl::FormatDuration(policy_.result_timeout), "; it was cancelled"));
  }
  stream_.reset();
  return s;
}

v1::OpenSession OpenRequestFor(const PilotConfig& config) {
  v1::OpenSession open;
  open.set_session_id(config.server().session_id());
  open.mutable_robot()->set_robot_id(config.server().robot_id());
  v1::CameraInfo* camera = open.mutable_robot()->mutable_camera();
  camera->set_camera_id(config.camera().source());
  camera->set_width(config.camera().width());
  camera->set_height(config.camera().height());
  camera->set_fps(config.camera().fps());
  *open.mutable_pipelines() = config.server().pipelines();
  *open.mutable_decoder() = config.server().decoder();
  return open;
}

client::ConnectionOptions ConnectionFor(const ServerLink& server) {
  client::ConnectionOptions connection;
  connection.address = server.address();
  connection.tls_ca_file = server.tls_ca_file();
  connection.tls_cert_file = server.tls_cert_file();
  connection.tls_key_file = server.tls_key_file();
  connection.tls_server_name = server.tls_server_name();
  connection.token_file = server.token_file();
  return connection;
}

}  // namespace diverlink::pilot
