// SPDX-License-Identifier: Apache-2.0

#include "server/service.h"

#include <atomic>
#include <optional>
#include <string>
#include <thread>
#include <utility>

#include "absl/strings/escaping.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "server/convert.h"
#include "server/frame_queue.h"
#include "server/log.h"

namespace diverlink::server {
namespace {

constexpr char kNamePrefix[] = "sessions/";
// How often a blocked watch checks for cancellation and draining.
constexpr absl::Duration kWatchPoll = absl::Milliseconds(100);

grpc::Status Draining() {
  return grpc::Status(
      grpc::StatusCode::UNAVAILABLE,
      "the server is shutting down; reconnect to resume the session");
}

// One image has no history to track over: its boxes are reported as found.
// Each call builds a session; its pipelines are kept for the next call, as
// many sets as calls may analyse at once.
SessionDefaults ForAnalysis(SessionDefaults defaults, int analysis_slots) {
  defaults.track_divers = false;
  defaults.pipeline_cache =
      std::make_shared<PipelineCache>(static_cast<size_t>(analysis_slots));
  return defaults;
}

}  // namespace

class DiverLinkService::StreamScope {
 public:
  explicit StreamScope(DiverLinkService& service) : service_(service) {
    MutexLock lock(&service_.mu_);
    ++service_.active_streams_;
    service_.metrics_.StreamStarted();
  }
  ~StreamScope() {
    MutexLock lock(&service_.mu_);
    --service_.active_streams_;
    service_.metrics_.StreamEnded();
  }

 private:
  DiverLinkService& service_;
};

bool DiverLinkService::WaitForStreamsToEnd(absl::Time deadline) {
  MutexLock lock(&mu_);
  auto none = [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    return active_streams_ == 0;
  };
  return mu_.AwaitWithDeadline(none, deadline);
}

DiverLinkService::DiverLinkService(SessionRegistry& registry,
                                   SessionDefaults analysis_defaults,
                                   int analysis_slots, ServerMetrics& metrics,
                                   const AccessPolicy* access)
    : registry_(registry),
      analysis_defaults_(
          ForAnalysis(std::move(analysis_defaults), analysis_slots)),
      analysis_gate_(analysis_slots),
      metrics_(metrics),
      access_(access) {}

absl::StatusOr<const Caller*> DiverLinkService::Authenticate(
    const grpc::ServerContext& context) const {
  if (access_ == nullptr) return nullptr;
  const auto& metadata = context.client_metadata();
  const auto it = metadata.find("authorization");
  const absl::string_view value =
      it == metadata.end()
          ? absl::string_view()
          : absl::string_view(it->second.data(), it->second.size());
  auto caller = access_->Authenticate(value);
  if (!caller.ok()) {
    LOG_INFO("unauthenticated call from ", context.peer(), ": ",
             caller.status().message());
  }
  return caller;
}

absl::Status DiverLinkService::Allow(const grpc::ServerContext& context,
                                     const Caller* caller, Action action,
                                     const SessionTarget& target) const {
  if (caller == nullptr) return absl::OkStatus();
  absl::Status allowed = Authorize(*caller, action, target);
  if (!allowed.ok()) {
    LOG_INFO("refused from ", context.peer(), ": ", allowed.message());
  }
  return allowed;
}

absl::StatusOr<std::shared_ptr<Session>> DiverLinkService::FindAllowed(
    const grpc::ServerContext& context, const std::string& name,
    Action action) {
  auto caller = Authenticate(context);
  if (!caller.ok()) return caller.status();
  auto session = FindByName(name);
  if (!session.ok()) return session.status();
  if (absl::Status s = Allow(context, *caller, action,
                             {(*session)->robot_id(), (*session)->owner()});
      !s.ok()) {
    return s;
  }
  return session;
}

grpc::Status DiverLinkService::StreamSession(
    grpc::ServerContext* context,
    grpc::ServerReaderWriter<v1::StreamSessionResponse,
                             v1::StreamSessionRequest>* stream) {
  StreamScope scope(*this);
  if (draining_.load()) return Draining();
  auto caller = Authenticate(*context);
  if (!caller.ok()) return ToGrpc(caller.status());
  v1::StreamSessionRequest request;
  if (!stream->Read(&request))
    return grpc::Status::OK;  // Client left before opening.
  if (!request.has_open()) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                        "the first message of a stream must be `open`");
  }
  const v1::OpenSession& open = request.open();
  auto attachment = registry_.Open(
      open, *caller == nullptr ? std::string() : (*caller)->identity,
      [&](const Session* existing) {
        return existing == nullptr
                   ? Allow(*context, *caller, Action::kStream,
                           {open.robot().robot_id(), ""})
                   : Allow(*context, *caller, Action::kStream,
                           {existing->robot_id(), existing->owner()});
      },
      [context] { context->TryCancel(); }, absl::Now());
  if (!attachment.ok()) {
    LOG_INFO("open refused for session \"",
             absl::CEscape(request.open().session_id().substr(0, 140)),
             "\" from ", context->peer(), ": ", attachment.status().ToString());
    return ToGrpc(attachment.status());
  }
  Session& session = *attachment->session;
  metrics_.SessionOpened(attachment->resumed);
  LOG_INFO(attachment->resumed ? "resumed" : "opened", " session ",
           session.id(), " for robot \"", request.open().robot().robot_id(),
           "\" from ", context->peer());

  v1::StreamSessionResponse response;
  v1::SessionOpened* opened = response.mutable_opened();
  session.Snapshot(*opened->mutable_session());
  opened->set_resumed(attachment->resumed);
  bool writing = stream->Write(response);

  // A reader thread keeps taking frames off the wire while this one
  // processes, so a robot whose camera outruns the server has its stale
  // frames dropped (reported in the next result) rather than queued in the
  // transport (frame_queue.h).
  FrameQueue frames(analysis_defaults_.frame_queue_size);
  std::atomic<bool> stop_reading{false};
  // Taken off the wire after the queue was abandoned; the reader's until
  // it is joined.
  FrameQueue::Unanswered pushed_too_late;
  std::thread reader([&] {
    v1::StreamSessionRequest next;
    while (stream->Read(&next)) {
      if (stop_reading.load()) break;
      metrics_.FrameReceived();
      const bool frame = next.has_frame();
      if (!frames.Push(Arrival{std::move(next), absl::Now()})) {
        ++(frame ? pushed_too_late.frames : pushed_too_late.other_messages);
      }
      next.Clear();
    }
    frames.Close();
  });
  grpc::Status status = grpc::Status::OK;
  Arrival arrival;
  uint32_t dropped = 0;
  while (writing && frames.Pop(arrival, dropped)) {
    v1::FrameResult* result = response.mutable_result();
    if (arrival.request.has_frame()) {
      // Only an image is analysed; a frame of client tokens goes straight
      // to the decoder.
      std::optional<AnalysisGate::Pass> pass;
      if (arrival.request.frame().has_image())
        pass.emplace(analysis_gate_.Enter());
      session.ProcessFrame(arrival.request.frame(), arrival.received, dropped,
                           *result);
    } else {
      session.CountDropped(dropped);
      result->Clear();
      result->set_dropped_frames(dropped);
      result->mutable_status()->set_code(grpc::StatusCode::INVALID_ARGUMENT);
      result->mutable_status()->set_message(
          "expected a frame: the session is already open");
    }
    metrics_.RecordResult(*result);
    writing = stream->Write(response);
    if (draining_.load() && !stop_reading.load()) {
      // Take nothing more off the wire, but keep answering what the reader
      // already took: the robot waits for those results, and the reader
      // (blocked in Read) only stops at the robot's next message.
      status = Draining();
      stop_reading.store(true);
    }
  }
  // The reader ends at the client's next message or half-close; a client
  // that is gone is cancelled so that its Read returns now.
  stop_reading.store(true);
  FrameQueue::Unanswered unanswered = frames.Abandon();
  if (!writing) context->TryCancel();
  reader.join();
  unanswered.frames += pushed_too_late.frames;
  unanswered.other_messages += pushed_too_late.other_messages;
  // The session counts frames; the metrics every message off the wire.
  if (unanswered.frames > 0) session.CountDropped(unanswered.frames);
  metrics_.FramesDropped(unanswered.frames + unanswered.other_messages);
  registry_.Detach(*attachment, absl::Now());
  LOG_INFO("stream of session ", session.id(), " ended",
           context->IsCancelled() ? " (cancelled)" : "");
  return status;
}

grpc::Status DiverLinkService::AnalyzeImage(
    grpc::ServerContext* context, const v1::AnalyzeImageRequest* request,
    v1::AnalyzeImageResponse* response) {
  auto caller = Authenticate(*context);
  if (!caller.ok()) return ToGrpc(caller.status());
  if (absl::Status s = Allow(*context, *caller, Action::kAnalyze, {"", ""});
      !s.ok()) {
    return ToGrpc(s);
  }
  // One frame through a throwaway session: the same checks and pipelines as
  // a stream, with no state kept.
  if (request->pipelines().diver_detector() == v1::DIVER_DETECTOR_MDPM) {
    // It would silently find nothing: MDPM needs T frames of a sequence.
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                        "pipelines.diver_detector: MDPM needs a sequence of "
                        "frames; stream them with StreamSession");
  }
  v1::OpenSession open;
  *open.mutable_pipelines() = request->pipelines();
  v1::FrameResult result;
  {
    // The gate bounds the pipelines built at once too: a call that misses
    // the cache builds a set (networks copied and run once, tens of MB),
    // and a burst of calls would otherwise build one each.
    AnalysisGate::Pass pass = analysis_gate_.Enter();
    auto session =
        Session::Create("analyze", open, analysis_defaults_, absl::Now());
    if (!session.ok()) return ToGrpc(session.status());
    if (!request->has_image()) {
      return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                          "image: required");
    }
    v1::Frame frame;
    *frame.mutable_image() = request->image();
    (*session)->ProcessFrame(frame, absl::Now(), /*dropped_before=*/0, result);
  }
  if (result.status().code() != 0) {
    return grpc::Status(static_cast<grpc::StatusCode>(result.status().code()),
                        result.status().message());
  }
  *response->mutable_divers() = result.divers();
  *response->mutable_hands() = result.hands();
  if (result.has_observed_token())
    *response->mutable_token() = result.observed_token();
  *response->mutable_timings() = result.timings();
  response->set_width(result.image_width());
  response->set_height(result.image_height());
  return grpc::Status::OK;
}

absl::StatusOr<std::shared_ptr<Session>> DiverLinkService::FindByName(
    const std::string& name) {
  if (!absl::StartsWith(name, kNamePrefix)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "name: \"", name, "\" is not of the form sessions/{session_id}"));
  }
  return registry_.Find(name.substr(sizeof(kNamePrefix) - 1), absl::Now());
}

grpc::Status DiverLinkService::ListSessions(
    grpc::ServerContext* context, const v1::ListSessionsRequest* request,
    v1::ListSessionsResponse* response) {
  auto caller = Authenticate(*context);
  if (!caller.ok()) return ToGrpc(caller.status());
  if (absl::Status s = Allow(*context, *caller, Action::kList, {"", ""});
      !s.ok()) {
    return ToGrpc(s);
  }
  if (request->page_size() < 0) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                        "page_size: must not be negative");
  }
  const int page_size =
      request->page_size() == 0 ? 100 : std::min(request->page_size(), 1000);
  // The page token is the last id of the previous page: stable while
  // sessions come and go.
  const std::string& after = request->page_token();
  int count = 0;
  for (const std::shared_ptr<Session>& s : registry_.List(absl::Now())) {
    if (!after.empty() && s->id() <= after) continue;
    // A console sees the sessions of its robots only.
    if (*caller != nullptr &&
        !Authorize(**caller, Action::kRead, {s->robot_id(), s->owner()}).ok()) {
      continue;
    }
    if (count == page_size) {
      response->set_next_page_token(response->sessions(count - 1).session_id());
      break;
    }
    s->Snapshot(*response->add_sessions());
    ++count;
  }
  return grpc::Status::OK;
}

grpc::Status DiverLinkService::GetSession(grpc::ServerContext* context,
                                          const v1::GetSessionRequest* request,
                                          v1::Session* response) {
  auto session = FindAllowed(*context, request->name(), Action::kRead);
  if (!session.ok()) return ToGrpc(session.status());
  (*session)->Snapshot(*response);
  return grpc::Status::OK;
}

grpc::Status DiverLinkService::UpdateSession(
    grpc::ServerContext* context, const v1::UpdateSessionRequest* request,
    v1::Session* response) {
  auto session =
      FindAllowed(*context, request->session().name(), Action::kOperate);
  if (!session.ok()) return ToGrpc(session.status());
  if (request->update_mask().paths_size() == 0) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                        "update_mask: names no field");
  }
  std::vector<std::string> paths(request->update_mask().paths().begin(),
                                 request->update_mask().paths().end());
  if (absl::Status s =
          (*session)->UpdateDecoder(request->session().decoder_config(), paths);
      !s.ok()) {
    return ToGrpc(s);
  }
  (*session)->Snapshot(*response);
  return grpc::Status::OK;
}

grpc::Status DiverLinkService::ResetSession(
    grpc::ServerContext* context, const v1::ResetSessionRequest* request,
    v1::Session* response) {
  auto session = FindAllowed(*context, request->name(), Action::kOperate);
  if (!session.ok()) return ToGrpc(session.status());
  (*session)->Reset();
  LOG_INFO("session ", (*session)->id(), " reset by ", context->peer());
  (*session)->Snapshot(*response);
  return grpc::Status::OK;
}

grpc::Status DiverLinkService::CloseSession(
    grpc::ServerContext* context, const v1::CloseSessionRequest* request,
    google::protobuf::Empty*) {
  auto session = FindAllowed(*context, request->name(), Action::kClose);
  if (!session.ok()) return ToGrpc(session.status());
  const std::string& id = (*session)->id();
  if (absl::Status s = registry_.Close(id); !s.ok()) return ToGrpc(s);
  LOG_INFO("session ", id, " closed by ", context->peer());
  return grpc::Status::OK;
}

grpc::Status DiverLinkService::WatchSession(
    grpc::ServerContext* context, const v1::WatchSessionRequest* request,
    grpc::ServerWriter<v1::WatchSessionResponse>* writer) {
  StreamScope scope(*this);
  if (draining_.load()) return Draining();
  auto session = FindAllowed(*context, request->name(), Action::kRead);
  if (!session.ok()) return ToGrpc(session.status());
  auto watcher = (*session)->AddWatcher(
      request->has_preview() ? &request->preview() : nullptr);
  if (!watcher.ok()) return ToGrpc(watcher.status());

  v1::WatchSessionResponse response;
  (*session)->Snapshot(*response.mutable_session());
  bool writing = writer->Write(response);
  grpc::Status status = grpc::Status::OK;
  while (writing && !context->IsCancelled()) {
    if (draining_.load()) {
      status = Draining();
      break;
    }
    const WatchQueue::PopResult got = (*watcher)->Pop(kWatchPoll, response);
    if (got == WatchQueue::PopResult::kClosed)
      break;  // Session closed or expired.
    if (got == WatchQueue::PopResult::kResult)
      writing = writer->Write(response);
  }
  (*session)->RemoveWatcher(*watcher);
  return status;
}

}  // namespace diverlink::server
