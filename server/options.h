// SPDX-License-Identifier: Apache-2.0
//
// diverlinkd's settings: built-in defaults, overridden by a config file
// (schema: server/config.proto), overridden by flags (server/main.cc).

#ifndef DIVERLINK_SERVER_OPTIONS_H_
#define DIVERLINK_SERVER_OPTIONS_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/time/time.h"
#include "perception/box_tracker.h"
#include "perception/gesture_vote.h"

namespace diverlink::server {

struct GrammarSource {
  std::string name;
  std::string path;
};

struct ServerOptions {
  // "host:port" or "unix:/path". Port 0 picks a free port.
  std::vector<std::string> listen = {"127.0.0.1:50051"};
  // Grammar files loaded at start, besides the built-ins.
  std::vector<GrammarSource> grammars;
  std::string default_grammar = "default";
  int hold_frames = 10;
  absl::Duration abandon_timeout = absl::Seconds(30);
  int max_sessions = 64;
  int max_sessions_per_identity = 8;
  absl::Duration session_ttl = absl::Seconds(60);
  int64_t max_frame_bytes = 8 << 20;
  int max_image_width = 4096;
  int max_image_height = 4096;
  int max_watchers_per_session = 8;
  int watch_queue_size = 64;
  int frame_queue_size = 1;
  int max_preview_side = 640;
  float max_preview_fps = 5;
  absl::Duration shutdown_grace = absl::Seconds(5);
  absl::Duration keepalive_time = absl::Seconds(10);
  absl::Duration keepalive_timeout = absl::Seconds(10);
  // A detector_model.proto description; empty: the built-in diver model.
  std::string diver_model;
  int perception_threads = 1;
  // Frames analysed at once; 0: cores / perception_threads.
  int analysis_slots = 0;
  // A crop-classifier description; empty: the built-in gesture CNN.
  std::string gesture_model;
  std::vector<std::string> hand_colours = {"skin-air", "skin-water"};
  // A gesture detector description (pipeline B); empty: the built-in
  // models/gesture-detector.
  std::string gesture_detector;
  int gesture_vote_frames = 0;  // 0: each recognizer's own (session.h).
  perception::BoxTrackerParams box_tracker;
  // TLS for TCP addresses: PEM files; no cert: plaintext. A client CA file
  // asks every client for a certificate it signed (mTLS).
  std::string tls_cert_file;
  std::string tls_key_file;
  std::string tls_client_ca_file;
  bool allow_insecure_remote = false;
  // server/access.proto; empty: no authentication.
  std::string access_file;
  // "host:port" of the Prometheus endpoint; empty: none.
  std::string metrics_listen;
  // "text" or "json".
  std::string log_format = "text";
  // A marker_deck.proto file; empty: the built-in deck.
  std::string marker_deck;
};

// Reads a config file over `options`: fields the file sets replace those in
// `options`. INVALID_ARGUMENT with "path:line:column" for a malformed file
// or "path: setting ..." for an out-of-range value; NOT_FOUND when it cannot
// be read. On error `options` is unchanged.
absl::Status ApplyConfigFile(const std::string& path, ServerOptions& options);

// Checks that every value is in range; INVALID_ARGUMENT naming the setting.
absl::Status ValidateOptions(const ServerOptions& options);

}  // namespace diverlink::server

#endif  // DIVERLINK_SERVER_OPTIONS_H_
