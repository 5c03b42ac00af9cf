// SPDX-License-Identifier: Apache-2.0
//
// The diverlink.v1.DiverLink service: adapts the API to sessions (server/)
// and the perception and fsm libraries. It parses requests, calls domain
// code and fills replies; it holds no per-robot state itself.
//
// Thread-safe: gRPC calls it from many threads. Each stream runs in its own
// handler thread (synchronous API), so a session's frames are processed in
// order and sessions run in parallel, at most `analysis_slots` frames at a
// time (analysis_gate.h). With an access policy every call
// carries a bearer token, checked before anything else is done.

#ifndef DIVERLINK_SERVER_SERVICE_H_
#define DIVERLINK_SERVER_SERVICE_H_

#include <atomic>

#include "common/mutex.h"
#include "diverlink/v1/diverlink.grpc.pb.h"
#include "server/access.h"
#include "server/analysis_gate.h"
#include "server/server_metrics.h"
#include "server/session_registry.h"

namespace diverlink::server {

class DiverLinkService final : public v1::DiverLink::Service {
 public:
  // `metrics` gets what the streams do. It and `access` (null: no
  // authentication) must outlive the service. At most `analysis_slots`
  // frames or images are analysed at once.
  DiverLinkService(SessionRegistry& registry, SessionDefaults analysis_defaults,
                   int analysis_slots, ServerMetrics& metrics,
                   const AccessPolicy* access = nullptr);

  // Asks every stream to end once it has answered the frames it already
  // read, and every watch after its current message; new streams are
  // refused with UNAVAILABLE.
  void StartDraining() { draining_.store(true); }

  // Frames waiting now for one of the analysis slots.
  int FramesAwaitingAnalysis() { return analysis_gate_.Waiting(); }

  // Waits until no stream or watch handler runs, or until `deadline`;
  // returns whether none runs.
  bool WaitForStreamsToEnd(absl::Time deadline);

  grpc::Status StreamSession(
      grpc::ServerContext* context,
      grpc::ServerReaderWriter<v1::StreamSessionResponse,
                               v1::StreamSessionRequest>* stream) override;
  grpc::Status AnalyzeImage(grpc::ServerContext* context,
                            const v1::AnalyzeImageRequest* request,
                            v1::AnalyzeImageResponse* response) override;
  grpc::Status ListSessions(grpc::ServerContext* context,
                            const v1::ListSessionsRequest* request,
                            v1::ListSessionsResponse* response) override;
  grpc::Status GetSession(grpc::ServerContext* context,
                          const v1::GetSessionRequest* request,
                          v1::Session* response) override;
  grpc::Status UpdateSession(grpc::ServerContext* context,
                             const v1::UpdateSessionRequest* request,
                             v1::Session* response) override;
  grpc::Status ResetSession(grpc::ServerContext* context,
                            const v1::ResetSessionRequest* request,
                            v1::Session* response) override;
  grpc::Status CloseSession(grpc::ServerContext* context,
                            const v1::CloseSessionRequest* request,
                            google::protobuf::Empty* response) override;
  grpc::Status WatchSession(
      grpc::ServerContext* context, const v1::WatchSessionRequest* request,
      grpc::ServerWriter<v1::WatchSessionResponse>* writer) override;

 private:
  // The session a resource name ("sessions/{id}") names.
  absl::StatusOr<std::shared_ptr<Session>> FindByName(const std::string& name);
  // The caller a call's token names: null when the server asks for no
  // tokens, UNAUTHENTICATED for a missing or unknown one.
  absl::StatusOr<const Caller*> Authenticate(
      const grpc::ServerContext& context) const;
  // OK when `caller` (null: anyone) may do `action` on `target`; refusals
  // are logged with the peer and identity.
  absl::Status Allow(const grpc::ServerContext& context, const Caller* caller,
                     Action action, const SessionTarget& target) const;
  // Authenticate, FindByName, then Allow `action` on that session.
  absl::StatusOr<std::shared_ptr<Session>> FindAllowed(
      const grpc::ServerContext& context, const std::string& name,
      Action action);

  // Counts a streaming handler while it runs.
  class StreamScope;

  SessionRegistry& registry_;
  const SessionDefaults analysis_defaults_;
  AnalysisGate analysis_gate_;
  ServerMetrics& metrics_;
  const AccessPolicy* const access_;
  std::atomic<bool> draining_{false};
  Mutex mu_;
  int active_streams_ ABSL_GUARDED_BY(mu_) = 0;
};

}  // namespace diverlink::server

#endif  // DIVERLINK_SERVER_SERVICE_H_
