// SPDX-License-Identifier: Apache-2.0

#include "server/options.h"

#include <filesystem>
#include <utility>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "common/proto_time.h"
#include "common/textproto.h"
#include "perception/hand_regions.h"
#include "server/config.pb.h"

namespace diverlink::server {
namespace {

// A path from the config file, relative to the file's folder `dir`.
std::string Resolve(const std::filesystem::path& dir, const std::string& path) {
  std::filesystem::path file(path);
  if (!file.empty() && file.is_relative()) file = dir / file;
  return file.string();
}

// The fields `config` sets, over `options.box_tracker`.
void ApplyBoxTracker(const BoxTrackerConfig& config, ServerOptions& options) {
  perception::BoxTrackerParams& p = options.box_tracker;
  if (config.has_process_noise()) p.process_noise = config.process_noise();
  if (config.has_measurement_noise())
    p.measurement_noise = config.measurement_noise();
  if (config.has_initial_velocity_noise())
    p.initial_velocity_noise = config.initial_velocity_noise();
  if (config.has_iou_gate()) p.iou_gate = config.iou_gate();
  if (config.has_max_coast()) p.max_coast = FromProto(config.max_coast());
  if (config.has_min_hits()) p.min_hits = static_cast<int>(config.min_hits());
  if (config.has_min_start_confidence())
    p.min_start_confidence = config.min_start_confidence();
  if (config.has_max_tracks())
    p.max_tracks = static_cast<int>(config.max_tracks());
}

}  // namespace

absl::Status ApplyConfigFile(const std::string& path, ServerOptions& result) {
  ServerConfig config;
  if (absl::Status s = ReadTextProtoFile(path, config); !s.ok()) return s;
  // Built on a copy so that a file with an error changes nothing.
  ServerOptions options = result;

  if (config.listen_size() > 0) {
    options.listen.assign(config.listen().begin(), config.listen().end());
  }
  const std::filesystem::path dir = std::filesystem::path(path).parent_path();
  for (const GrammarFile& g : config.grammar()) {
    if (g.name().empty() || g.path().empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ": every grammar needs a name and a path"));
    }
    std::filesystem::path file(g.path());
    if (file.is_relative()) file = dir / file;
    options.grammars.push_back({g.name(), file.string()});
  }
  if (config.has_default_grammar())
    options.default_grammar = config.default_grammar();
  if (config.has_hold_frames())
    options.hold_frames = static_cast<int>(config.hold_frames());
  if (config.has_abandon_timeout())
    options.abandon_timeout = FromProto(config.abandon_timeout());
  if (config.has_max_sessions())
    options.max_sessions = static_cast<int>(config.max_sessions());
  if (config.has_max_sessions_per_identity()) {
    options.max_sessions_per_identity =
        static_cast<int>(config.max_sessions_per_identity());
  }
  if (config.has_session_ttl())
    options.session_ttl = FromProto(config.session_ttl());
  if (config.has_max_frame_bytes()) {
    options.max_frame_bytes = static_cast<int64_t>(config.max_frame_bytes());
  }
  if (config.has_max_image_width()) {
    options.max_image_width = static_cast<int>(config.max_image_width());
  }
  if (config.has_max_image_height()) {
    options.max_image_height = static_cast<int>(config.max_image_height());
  }
  if (config.has_max_watchers_per_session()) {
    options.max_watchers_per_session =
        static_cast<int>(config.max_watchers_per_session());
  }
  if (config.has_watch_queue_size()) {
    options.watch_queue_size = static_cast<int>(config.watch_queue_size());
  }
  if (config.has_frame_queue_size())
    options.frame_queue_size = static_cast<int>(config.frame_queue_size());
  if (config.has_max_preview_side())
    options.max_preview_side = static_cast<int>(config.max_preview_side());
  if (config.has_max_preview_fps())
    options.max_preview_fps = config.max_preview_fps();
  if (config.has_shutdown_grace())
    options.shutdown_grace = FromProto(config.shutdown_grace());
  if (config.has_keepalive_time())
    options.keepalive_time = FromProto(config.keepalive_time());
  if (config.has_keepalive_timeout())
    options.keepalive_timeout = FromProto(config.keepalive_timeout());
  if (config.has_diver_model())
    options.diver_model = Resolve(dir, config.diver_model());
  if (config.has_perception_threads()) {
    options.perception_threads = static_cast<int>(config.perception_threads());
  }
  if (config.has_analysis_slots())
    options.analysis_slots = static_cast<int>(config.analysis_slots());
  if (config.has_gesture_model())
    options.gesture_model = Resolve(dir, config.gesture_model());
  if (config.hand_colours_size() > 0) {
    options.hand_colours.assign(config.hand_colours().begin(),
                                config.hand_colours().end());
  }
  if (config.has_gesture_vote_frames()) {
    options.gesture_vote_frames =
        static_cast<int>(config.gesture_vote_frames());
  }
  if (config.has_box_tracker()) ApplyBoxTracker(config.box_tracker(), options);
  if (config.has_gesture_detector())
    options.gesture_detector = Resolve(dir, config.gesture_detector());
  if (config.has_tls()) {
    options.tls_cert_file = Resolve(dir, config.tls().cert_file());
    options.tls_key_file = Resolve(dir, config.tls().key_file());
    options.tls_client_ca_file = Resolve(dir, config.tls().client_ca_file());
  }
  if (config.has_allow_insecure_remote())
    options.allow_insecure_remote = config.allow_insecure_remote();
  if (config.has_access_file())
    options.access_file = Resolve(dir, config.access_file());
  if (config.has_metrics_listen())
    options.metrics_listen = config.metrics_listen();
  if (config.has_log_format()) options.log_format = config.log_format();
  if (config.has_marker_deck())
    options.marker_deck = Resolve(dir, config.marker_deck());
  if (absl::Status s = ValidateOptions(options); !s.ok()) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": ", s.message()));
  }
  result = std::move(options);
  return absl::OkStatus();
}

absl::Status ValidateOptions(const ServerOptions& o) {
  auto bad = [](absl::string_view what) {
    return absl::InvalidArgumentError(absl::StrCat("setting ", what));
  };
  if (o.listen.empty()) return bad("listen: needs at least one address");
  if (o.hold_frames < 1 || o.hold_frames > 1000)
    return bad("hold_frames: must be 1-1000");
  if (o.abandon_timeout <= absl::ZeroDuration())
    return bad("abandon_timeout: must be positive");
  if (o.max_sessions < 1) return bad("max_sessions: must be at least 1");
  if (o.max_sessions_per_identity < 1)
    return bad("max_sessions_per_identity: must be at least 1");
  if (o.session_ttl <= absl::ZeroDuration())
    return bad("session_ttl: must be positive");
  if (o.max_frame_bytes < 1024 || o.max_frame_bytes > (int64_t{256} << 20)) {
    return bad("max_frame_bytes: must be 1 KiB-256 MiB");
  }
  if (o.max_image_width < 1 || o.max_image_height < 1 ||
      o.max_image_width > 16384 || o.max_image_height > 16384) {
    return bad("max_image_width/height: must be 1-16384");
  }
  if (o.max_watchers_per_session < 0)
    return bad("max_watchers_per_session: must be >= 0");
  if (o.watch_queue_size < 1)
    return bad("watch_queue_size: must be at least 1");
  if (o.frame_queue_size < 1 || o.frame_queue_size > 64)
    return bad("frame_queue_size: must be 1-64");
  if (o.log_format != "text" && o.log_format != "json")
    return bad(absl::StrCat("log_format: \"", o.log_format,
                            "\" is neither \"text\" nor \"json\""));
  if (!o.metrics_listen.empty() &&
      (absl::StartsWith(o.metrics_listen, "unix:") ||
       o.metrics_listen.rfind(':') == std::string::npos)) {
    return bad(absl::StrCat("metrics_listen: \"", o.metrics_listen,
                            "\" is not host:port"));
  }
  if (o.max_preview_side < 16 || o.max_preview_side > 4096)
    return bad("max_preview_side: must be 16-4096");
  if (!(o.max_preview_fps > 0 && o.max_preview_fps <= 100))
    return bad("max_preview_fps: must be above 0 and at most 100");
  if (o.perception_threads < 1 || o.perception_threads > 64)
    return bad("perception_threads: must be 1-64");
  if (o.analysis_slots < 0 || o.analysis_slots > 256)
    return bad("analysis_slots: must be 0 (one per core) to 256");
  if (o.hand_colours.empty()) return bad("hand_colours: name at least one");
  if (absl::Status s = perception::HandColourPresets(o.hand_colours).status();
      !s.ok())
    return bad(absl::StrCat("hand_colours: ", s.message()));
  if (o.gesture_vote_frames < 0 ||
      o.gesture_vote_frames > perception::GestureVote::kMaxWindowFrames) {
    return bad(absl::StrCat(
        "gesture_vote_frames: must be 0 (each recognizer's own) to ",
        perception::GestureVote::kMaxWindowFrames));
  }
  if (absl::Status s = perception::ValidateBoxTrackerParams(o.box_tracker);
      !s.ok())
    return bad(s.message());
  if (o.tls_cert_file.empty() != o.tls_key_file.empty())
    return bad("tls: needs both cert_file and key_file");
  if (!o.tls_client_ca_file.empty() && o.tls_cert_file.empty())
    return bad("tls.client_ca_file: needs the server's cert_file and key_file");
  if (o.shutdown_grace < absl::ZeroDuration())
    return bad("shutdown_grace: must be >= 0");
  // gRPC takes milliseconds as an int.
  for (const auto& [name, d] : {std::pair{"keepalive_time", o.keepalive_time},
                                {"keepalive_timeout", o.keepalive_timeout}}) {
    if (d < absl::Milliseconds(1) || d > absl::Hours(24))
      return bad(absl::StrCat(name, ": must be in [1 ms, 24 h], got ",
                              absl::FormatDuration(d)));
  }
  return absl::OkStatus();
}

}  // namespace diverlink::server
