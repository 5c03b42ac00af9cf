// SPDX-License-Identifier: Apache-2.0
//
// An HTTP endpoint serving GET /metrics (Prometheus' text format) on its
// own thread, so that a scrape never waits on a frame. Plain HTTP: bind it
// to loopback or a private network (docs/deploy.md).

#ifndef DIVERLINK_SERVER_METRICS_ENDPOINT_H_
#define DIVERLINK_SERVER_METRICS_ENDPOINT_H_

#include <atomic>
#include <functional>
#include <memory>
#include <string>
#include <thread>

#include "absl/status/statusor.h"

namespace httplib {
class Server;
}

namespace diverlink::server {

class MetricsEndpoint {
 public:
  // Serves `render()`'s text at http://`address`/metrics ("host:port"; port
  // 0 picks a free one). INVALID_ARGUMENT for a malformed address,
  // UNAVAILABLE when it cannot be bound.
  static absl::StatusOr<std::unique_ptr<MetricsEndpoint>> Start(
      const std::string& address, std::function<std::string()> render);

  MetricsEndpoint(const MetricsEndpoint&) = delete;
  MetricsEndpoint& operator=(const MetricsEndpoint&) = delete;
  // Stops serving and joins the thread.
  ~MetricsEndpoint();

  // "host:port" with the bound port.
  const std::string& address() const { return address_; }

 private:
  MetricsEndpoint() = default;

  std::unique_ptr<httplib::Server> http_;
  std::thread thread_;
  std::atomic<bool> finished_{false};  // The serving loop returned.
  std::string address_;
};

}  // namespace diverlink::server

#endif  // DIVERLINK_SERVER_METRICS_ENDPOINT_H_
