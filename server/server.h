// SPDX-License-Identifier: Apache-2.0
//
// The diverlinkd server: loads grammars, serves diverlink.v1.DiverLink with
// the standard gRPC health service and server reflection on every listen
// address, frees expired sessions, serves Prometheus metrics when asked,
// and shuts down gracefully.

#ifndef DIVERLINK_SERVER_SERVER_H_
#define DIVERLINK_SERVER_SERVER_H_

#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/status/statusor.h"
#include "common/mutex.h"
#include "grpcpp/server.h"
#include "server/access.h"
#include "server/metrics_endpoint.h"
#include "server/options.h"
#include "server/server_metrics.h"
#include "server/service.h"
#include "server/session_registry.h"

namespace diverlink::server {

// Loads the built-in grammars and the files `options` names; a file may
// replace a built-in. Errors carry file:line:column.
absl::StatusOr<SessionDefaults> LoadSessionDefaults(
    const ServerOptions& options);

class DiverLinkServer {
 public:
  // Validates options, loads grammars and the access file and starts
  // serving. INVALID_ARGUMENT for bad settings, grammar or access files or
  // plaintext on a non-loopback address (unless allowed), NOT_FOUND or
  // PERMISSION_DENIED for files it cannot or must not read, UNAVAILABLE
  // when an address (metrics_listen's included) cannot be bound.
  static absl::StatusOr<std::unique_ptr<DiverLinkServer>> Start(
      const ServerOptions& options);

  DiverLinkServer(const DiverLinkServer&) = delete;
  DiverLinkServer& operator=(const DiverLinkServer&) = delete;
  ~DiverLinkServer();

  // The bound addresses, with the ports picked for port 0.
  const std::vector<std::string>& addresses() const { return addresses_; }
  // The metrics endpoint's "host:port"; empty when metrics_listen is unset.
  std::string metrics_address() const {
    return metrics_endpoint_ ? metrics_endpoint_->address() : "";
  }

  // Reports NOT_SERVING, lets streams finish their current frame and end
  // (UNAVAILABLE), cancels what is left after the grace period, and frees
  // all sessions. Idempotent; returns when the server has stopped.
  void Shutdown();

 private:
  DiverLinkServer(const ServerOptions& options, SessionDefaults defaults,
                  std::unique_ptr<const AccessPolicy> access);
  void ReapLoop();

  const ServerOptions options_;
  const int analysis_slots_;  // options_.analysis_slots, 0 worked out.
  const std::unique_ptr<const AccessPolicy> access_;  // Null: no auth.
  SessionRegistry registry_;
  ServerMetrics metrics_;
  DiverLinkService service_;
  std::unique_ptr<MetricsEndpoint> metrics_endpoint_;  // Null: none.
  std::unique_ptr<grpc::Server> server_;
  std::vector<std::string> addresses_;
  Notification stop_reaper_;
  std::thread reaper_;
  bool shut_down_ = false;
};

}  // namespace diverlink::server

#endif  // DIVERLINK_SERVER_SERVER_H_
