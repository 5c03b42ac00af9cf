// SPDX-License-Identifier: Apache-2.0

#include "server/metrics_endpoint.h"

#include <httplib.h>

#include <chrono>
#include <utility>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"

namespace diverlink::server {

absl::StatusOr<std::unique_ptr<MetricsEndpoint>> MetricsEndpoint::Start(
    const std::string& address, std::function<std::string()> render) {
  const size_t colon = address.rfind(':');
  int port = -1;
  if (colon == std::string::npos || colon == 0 ||
      !absl::SimpleAtoi(address.substr(colon + 1), &port) || port < 0 ||
      port > 65535) {
    return absl::InvalidArgumentError(
        absl::StrCat("metrics_listen \"", address, "\": expected host:port"));
  }
  std::string host = address.substr(0, colon);
  if (host.size() > 2 && host.front() == '[' && host.back() == ']') {
    host = host.substr(1, host.size() - 2);  // [::1]:9464
  }
  std::unique_ptr<MetricsEndpoint> endpoint(new MetricsEndpoint());
  endpoint->http_ = std::make_unique<httplib::Server>();
  httplib::Server& http = *endpoint->http_;
  // One worker: scrapes come every few seconds from one or two scrapers,
  // and the robot's computer has few cores to spare.
  http.new_task_queue = [] { return new httplib::ThreadPool(1); };
  http.set_read_timeout(5);
  http.set_write_timeout(5);
  http.Get("/metrics", [render = std::move(render)](const httplib::Request&,
                                                    httplib::Response& res) {
    res.set_content(render(), "text/plain; version=0.0.4; charset=utf-8");
  });
  if (port == 0) {
    port = http.bind_to_any_port(host);
    if (port < 0) {
      return absl::UnavailableError(
          absl::StrCat("metrics_listen \"", address, "\": cannot bind"));
    }
  } else if (!http.bind_to_port(host, port)) {
    return absl::UnavailableError(absl::StrCat("metrics_listen \"", address,
                                               "\": cannot bind (in use?)"));
  }
  endpoint->address_ = absl::StrCat(address.substr(0, colon), ":", port);
  endpoint->thread_ = std::thread([&http, &finished = endpoint->finished_] {
    http.listen_after_bind();
    finished.store(true);
  });
  return endpoint;
}

MetricsEndpoint::~MetricsEndpoint() {
  if (!thread_.joinable()) return;  // Start failed before serving.
  // stop() is a no-op until the loop runs: wait for it to start (or fail).
  while (!http_->is_running() && !finished_.load()) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  http_->stop();
  thread_.join();
}

}  // namespace diverlink::server
