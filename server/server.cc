// SPDX-License-Identifier: Apache-2.0

#include "server/server.h"

#include <malloc.h>
#include <sched.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <functional>
#include <utility>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "common/textproto.h"
#include "fsm/builtin_grammars.h"
#include "grpcpp/ext/proto_server_reflection_plugin.h"
#include "grpcpp/health_check_service_interface.h"
#include "grpcpp/security/server_credentials.h"
#include "grpcpp/server_builder.h"
#include "opencv2/core/utility.hpp"
#include "perception/builtin_models.h"
#include "perception/detector_gesture_recognizer.h"
#include "perception/region_gesture_recognizer.h"
#include "server/log.h"

namespace diverlink::server {
namespace {

constexpr char kServiceName[] = "diverlink.v1.DiverLink";

// A stale socket file from a previous run would make the bind fail.
void RemoveStaleUnixSocket(const std::string& address) {
  if (!absl::StartsWith(address, "unix:")) return;
  std::string path = address.substr(5);
  struct stat st;
  if (::lstat(path.c_str(), &st) == 0 && S_ISSOCK(st.st_mode))
    ::unlink(path.c_str());
}

// analysis_slots, with 0 worked out from the CPUs this process may run on.
int AnalysisSlots(const ServerOptions& options) {
  if (options.analysis_slots > 0) return options.analysis_slots;
  cpu_set_t cpus;
  const int cores =
      sched_getaffinity(0, sizeof(cpus), &cpus) == 0 ? CPU_COUNT(&cpus) : 1;
  return std::max(1, cores / options.perception_threads);
}

bool IsLoopback(const std::string& address) {
  return absl::StartsWith(address, "unix:") ||
         absl::StartsWith(address, "127.") ||
         absl::StartsWith(address, "localhost:") ||
         absl::StartsWith(address, "[::1]:");
}

// The credentials TCP addresses listen with: TLS (mutual when a client CA
// is set) or plaintext. NOT_FOUND naming a PEM file that cannot be read.
absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> TcpCredentials(
    const ServerOptions& options) {
  if (options.tls_cert_file.empty()) return grpc::InsecureServerCredentials();
  grpc::SslServerCredentialsOptions ssl;
  grpc::SslServerCredentialsOptions::PemKeyCertPair pair;
  if (absl::Status s = ReadTextFile(options.tls_cert_file, pair.cert_chain);
      !s.ok()) {
    return absl::NotFoundError(
        absl::StrCat("setting tls.cert_file: ", s.message()));
  }
  if (absl::Status s = ReadTextFile(options.tls_key_file, pair.private_key);
      !s.ok()) {
    return absl::NotFoundError(
        absl::StrCat("setting tls.key_file: ", s.message()));
  }
  ssl.pem_key_cert_pairs.push_back(std::move(pair));
  if (!options.tls_client_ca_file.empty()) {
    if (absl::Status s =
            ReadTextFile(options.tls_client_ca_file, ssl.pem_root_certs);
        !s.ok()) {
      return absl::NotFoundError(
          absl::StrCat("setting tls.client_ca_file: ", s.message()));
    }
    ssl.client_certificate_request =
        GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY;
  }
  return grpc::SslServerCredentials(ssl);
}

// "host:port" with the picked port in place of port 0.
std::string WithPort(const std::string& address, int port) {
  if (absl::StartsWith(address, "unix:")) return address;
  const size_t colon = address.rfind(':');
  return absl::StrCat(address.substr(0, colon), ":", port);
}

using LoadedModel = std::shared_ptr<const perception::LoadedDetectorModel>;

// The model a setting names (a description's path), else the built-in
// `builtin`. `check` is its consumer's Create, run here once so that a model
// of the wrong kind stops the server rather than every session. Errors name
// the setting.
absl::StatusOr<LoadedModel> LoadModelSetting(
    absl::string_view setting, const std::string& path,
    absl::string_view builtin,
    const std::function<absl::Status(const LoadedModel&)>& check) {
  auto model = path.empty() ? perception::LoadBuiltinDetectorModel(builtin)
                            : perception::LoadDetectorModel(path);
  if (!model.ok()) {
    return absl::Status(
        model.status().code(),
        absl::StrCat("setting ", setting, ": ", model.status().message()));
  }
  if (absl::Status s = check(*model); !s.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat("setting ", setting, ": ", s.message()));
  }
  return model;
}

}  // namespace

absl::StatusOr<SessionDefaults> LoadSessionDefaults(
    const ServerOptions& options) {
  SessionDefaults d;
  for (const std::string& name : fsm::BuiltinGrammarNames()) {
    auto g = fsm::LoadBuiltinGrammar(name);
    if (!g.ok()) return g.status();
    d.grammars[name] = *std::move(g);
  }
  for (const GrammarSource& source : options.grammars) {
    auto g = fsm::Grammar::LoadFile(source.path);
    if (!g.ok()) return g.status();
    d.grammars[source.name] = *std::move(g);
  }
  if (!d.grammars.contains(options.default_grammar)) {
    return absl::InvalidArgumentError(
        absl::StrCat("setting default_grammar: no grammar named \"",
                     options.default_grammar, "\""));
  }
  d.default_grammar = options.default_grammar;
  d.decoder.hold_frames = options.hold_frames;
  d.decoder.abandon_timeout = options.abandon_timeout;
  d.gesture_vote_frames = options.gesture_vote_frames;
  d.box_tracker = options.box_tracker;
  d.max_frame_bytes = options.max_frame_bytes;
  d.image_limits.max_width = options.max_image_width;
  d.image_limits.max_height = options.max_image_height;
  d.max_watchers = options.max_watchers_per_session;
  d.watch_queue_size = options.watch_queue_size;
  d.frame_queue_size = options.frame_queue_size;
  d.max_preview_side = options.max_preview_side;
  d.max_preview_fps = options.max_preview_fps;
  auto diver_model = LoadModelSetting(
      "diver_model", options.diver_model, perception::kDefaultDiverModel,
      [](const LoadedModel& m) {
        return perception::OnnxDetector::Create(m).status();
      });
  if (!diver_model.ok()) return diver_model.status();
  d.diver_model = *std::move(diver_model);

  auto bank = perception::BuiltinContourBank();
  if (!bank.ok()) return bank.status();
  auto colours = perception::HandColourPresets(options.hand_colours);
  if (!colours.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat("setting hand_colours: ", colours.status().message()));
  }
  d.gestures.regions.colours = *std::move(colours);
  auto gesture_model = LoadModelSetting(
      "gesture_model", options.gesture_model, perception::kDefaultGestureModel,
      [&](const LoadedModel& m) {
        return perception::RegionGestureRecognizer::Create(d.gestures, *bank, m)
            .status();
      });
  if (!gesture_model.ok()) return gesture_model.status();
  d.gesture_model = *std::move(gesture_model);
  d.contour_bank = *std::move(bank);

  // Pipeline B: the setting's model, else the built-in one.
  auto gesture_detector = LoadModelSetting(
      "gesture_detector", options.gesture_detector,
      perception::kDefaultGestureDetector, [&](const LoadedModel& m) {
        return perception::DetectorGestureRecognizer::Create(
                   d.gesture_detection, m)
            .status();
      });
  if (!gesture_detector.ok()) return gesture_detector.status();
  d.gesture_detector = *std::move(gesture_detector);

  auto deck = options.marker_deck.empty()
                  ? perception::MarkerCardDeck::Builtin()
                  : perception::MarkerCardDeck::LoadFile(options.marker_deck);
  if (!deck.ok()) {
    return absl::Status(
        deck.status().code(),
        absl::StrCat("setting marker_deck: ", deck.status().message()));
  }
  d.marker_deck = *std::move(deck);
  return d;
}

DiverLinkServer::DiverLinkServer(const ServerOptions& options,
                                 SessionDefaults defaults,
                                 std::unique_ptr<const AccessPolicy> access)
    : options_(options),
      analysis_slots_(AnalysisSlots(options)),
      access_(std::move(access)),
      registry_(defaults, options.max_sessions,
                options.max_sessions_per_identity, options.session_ttl),
      metrics_([this] { return registry_.CountByState(); },
               [this] { return service_.FramesAwaitingAnalysis(); }),
      service_(registry_, defaults, analysis_slots_, metrics_, access_.get()) {
  LOG_INFO("analysing up to ", analysis_slots_, " frames at a time with ",
           options.perception_threads, " OpenCV thread",
           options.perception_threads == 1 ? "" : "s", " each");
}

absl::StatusOr<std::unique_ptr<DiverLinkServer>> DiverLinkServer::Start(
    const ServerOptions& options) {
  if (absl::Status s = ValidateOptions(options); !s.ok()) return s;
  // OpenCV's pool is process-wide: it bounds each frame's inference, while
  // concurrent sessions run on their own stream threads. Set before the
  // models load, so that loading keeps to it too.
  cv::setNumThreads(options.perception_threads);
  auto defaults = LoadSessionDefaults(options);
  if (!defaults.ok()) return defaults.status();

  std::unique_ptr<const AccessPolicy> access;
  if (!options.access_file.empty()) {
    auto policy = AccessPolicy::FromFile(options.access_file);
    if (!policy.ok()) return policy.status();
    access = *std::move(policy);
  }
  const bool tls = !options.tls_cert_file.empty();
  for (const std::string& address : options.listen) {
    if (!tls && !IsLoopback(address) && !options.allow_insecure_remote) {
      return absl::InvalidArgumentError(absl::StrCat(
          "listen ", address,
          ": plaintext on a non-loopback address would let anyone on the "
          "network read the frames",
          access ? " and tokens" : " and command the robots",
          "; set tls (cert and key) or allow_insecure_remote"));
    }
  }
  auto tcp_credentials = TcpCredentials(options);
  if (!tcp_credentials.ok()) return tcp_credentials.status();

  std::unique_ptr<DiverLinkServer> server(
      new DiverLinkServer(options, *std::move(defaults), std::move(access)));
  if (!options.metrics_listen.empty()) {
    auto endpoint = MetricsEndpoint::Start(
        options.metrics_listen,
        [metrics = &server->metrics_] { return metrics->Render(); });
    if (!endpoint.ok()) return endpoint.status();
    server->metrics_endpoint_ = *std::move(endpoint);
  }
  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  // Frames up to max_frame_bytes get a per-frame error when too big; only a
  // message far beyond it is refused by the transport (ending the stream).
  const int64_t transport_limit =
      std::min<int64_t>(2 * options.max_frame_bytes + (1 << 20), INT32_MAX);
  builder.SetMaxReceiveMessageSize(static_cast<int>(transport_limit));
  // Without this, a second server could bind the same port and steal half
  // the connections.
  builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
  // Pings find connections gone half-open (config.proto: keepalive_time);
  // with no limit on pings between data frames, an idle stream whose
  // robot dies later is found too.
  builder.AddChannelArgument(
      GRPC_ARG_KEEPALIVE_TIME_MS,
      static_cast<int>(absl::ToInt64Milliseconds(options.keepalive_time)));
  builder.AddChannelArgument(
      GRPC_ARG_KEEPALIVE_TIMEOUT_MS,
      static_cast<int>(absl::ToInt64Milliseconds(options.keepalive_timeout)));
  builder.AddChannelArgument(GRPC_ARG_HTTP2_MAX_PINGS_WITHOUT_DATA, 0);
  std::vector<int> ports(options.listen.size(), 0);
  for (size_t i = 0; i < options.listen.size(); ++i) {
    const std::string& address = options.listen[i];
    const bool unix_socket = absl::StartsWith(address, "unix:");
    if (!tls && !IsLoopback(address)) {
      LOG_WARNING("listening on ", address,
                  " without TLS (allow_insecure_remote): anyone who reaches "
                  "it can read what crosses it");
    }
    RemoveStaleUnixSocket(address);
    builder.AddListeningPort(
        address,
        unix_socket ? grpc::InsecureServerCredentials() : *tcp_credentials,
        &ports[i]);
  }
  builder.RegisterService(&server->service_);
  server->server_ = builder.BuildAndStart();
  if (!server->server_) {
    return absl::UnavailableError(
        absl::StrCat("cannot listen on ", absl::StrJoin(options.listen, ", ")));
  }
  for (size_t i = 0; i < options.listen.size(); ++i) {
    if (ports[i] == 0) {
      server->server_->Shutdown();
      server->server_->Wait();
      server->server_.reset();
      return absl::UnavailableError(
          absl::StrCat("cannot listen on ", options.listen[i]));
    }
    server->addresses_.push_back(WithPort(options.listen[i], ports[i]));
  }
  grpc::HealthCheckServiceInterface* health =
      server->server_->GetHealthCheckService();
  health->SetServingStatus(kServiceName, true);
  health->SetServingStatus(true);
  server->reaper_ = std::thread([s = server.get()] { s->ReapLoop(); });
  return server;
}

void DiverLinkServer::ReapLoop() {
  const absl::Duration period = std::clamp(
      options_.session_ttl / 4, absl::Milliseconds(50), absl::Seconds(1));
  while (!stop_reaper_.WaitForNotificationWithTimeout(period)) {
    if (int freed = registry_.Reap(absl::Now()); freed > 0) {
      LOG_INFO("freed ", freed, " expired session", freed == 1 ? "" : "s");
      // Each session held its own networks' buffers (tens of MB): give the
      // pages back rather than keep them in malloc's per-thread arenas.
      malloc_trim(0);
    }
  }
}

void DiverLinkServer::Shutdown() {
  if (shut_down_ || !server_) return;
  shut_down_ = true;
  LOG_INFO("shutting down: streams have ",
           absl::FormatDuration(options_.shutdown_grace), " to finish");
  server_->GetHealthCheckService()->Shutdown();
  service_.StartDraining();
  // Streams end after their current frame; a stream whose robot sends
  // nothing is cancelled when the grace period is over. (gRPC's own
  // Shutdown deadline is not used for this: after a client-cancelled stream
  // it waits the whole deadline even when no handler runs.)
  if (!service_.WaitForStreamsToEnd(absl::Now() + options_.shutdown_grace)) {
    LOG_WARNING("grace period over: cancelling the streams still open");
  }
  server_->Shutdown(std::chrono::system_clock::now());
  server_->Wait();
  stop_reaper_.Notify();
  if (reaper_.joinable()) reaper_.join();
  registry_.CloseAll();
  LOG_INFO("stopped");
}

DiverLinkServer::~DiverLinkServer() { Shutdown(); }

}  // namespace diverlink::server
