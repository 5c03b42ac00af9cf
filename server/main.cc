// SPDX-License-Identifier: Apache-2.0
//
// diverlinkd: the diverlink perception server.
//
//   diverlinkd [--config=FILE] [--listen=ADDR,...] [--grammar=NAME=PATH,...]
//   ...
//
// Settings come from the built-in defaults, then the config file, then
// flags. SIGINT or SIGTERM shuts down gracefully.

#include <signal.h>

#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

#include "absl/container/flat_hash_set.h"
#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/reflection.h"
#include "absl/flags/usage.h"
#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "perception/gesture_vote.h"
#include "server/log.h"
#include "server/server.h"

ABSL_FLAG(std::string, config, "",
          "Config file (protobuf text, schema server/config.proto).");
ABSL_FLAG(std::vector<std::string>, listen, {"127.0.0.1:50051"},
          "Comma-separated listen addresses: host:port or unix:/path. Port 0 "
          "picks a free port.");
ABSL_FLAG(
    std::vector<std::string>, grammar, {},
    "Comma-separated NAME=PATH grammar files to load besides the built-ins.");
ABSL_FLAG(std::string, default_grammar, "default",
          "Grammar of sessions that name none.");
ABSL_FLAG(int, hold_frames, 10,
          "Frames a token must be held before it is accepted.");
ABSL_FLAG(absl::Duration, abandon_timeout, absl::Seconds(30),
          "A partial instruction idle this long is abandoned.");
ABSL_FLAG(int, max_sessions, 64, "Live sessions at most.");
ABSL_FLAG(absl::Duration, session_ttl, absl::Seconds(60),
          "A detached session is freed after this long.");
ABSL_FLAG(int64_t, max_frame_bytes, 8 << 20,
          "Largest encoded image per frame, in bytes.");
ABSL_FLAG(absl::Duration, shutdown_grace, absl::Seconds(5),
          "On SIGINT/SIGTERM, streams get this long to finish.");
ABSL_FLAG(std::string, diver_model, "",
          "CNN diver detector model description (detector_model.proto); "
          "empty: the built-in models/diver-compact.");
ABSL_FLAG(int, perception_threads, 1,
          "Threads OpenCV may use for one frame's inference.");
ABSL_FLAG(int, analysis_slots, 0,
          "Frames analysed at once across sessions; 0: the cores divided by "
          "perception_threads.");
ABSL_FLAG(std::string, gesture_model, "",
          "Gesture CNN description (a crop classifier, detector_model.proto); "
          "empty: the built-in models/gesture-cnn.");
ABSL_FLAG(std::string, gesture_detector, "",
          "End-to-end gesture detector description (pipeline B, "
          "detector_model.proto, gesture class names); empty: the built-in "
          "models/gesture-detector.");
ABSL_FLAG(std::vector<std::string>, hand_colours,
          std::vector<std::string>({"skin-air", "skin-water"}),
          "Hand colour presets of sessions that name none, comma-separated "
          "(docs/gestures.md).");
ABSL_FLAG(int, gesture_vote_frames, 0,
          "Frames each hand's gesture is voted over in sessions that set "
          "none, 1-30; 0: each recognizer's own, 3 for the detector + CNN "
          "and 5 for the others (docs/gestures.md).");
ABSL_FLAG(std::string, tls_cert, "",
          "PEM server certificate for TLS on the TCP addresses (with "
          "--tls_key).");
ABSL_FLAG(std::string, tls_key, "", "PEM private key of --tls_cert.");
ABSL_FLAG(std::string, tls_client_ca, "",
          "PEM CA certificates; set: clients must present a certificate they "
          "signed (mTLS).");
ABSL_FLAG(bool, allow_insecure_remote, false,
          "Serve plaintext on non-loopback addresses (trusted networks only).");
ABSL_FLAG(std::string, access_file, "",
          "Access file of per-role tokens (server/access.proto); empty: no "
          "authentication.");
ABSL_FLAG(std::string, metrics_listen, "",
          "host:port of a plain-HTTP Prometheus endpoint (/metrics); port 0 "
          "picks a free one; empty: none.");
ABSL_FLAG(std::string, log_format, "text",
          "\"text\", or \"json\" for one JSON object per log line.");
ABSL_FLAG(std::string, marker_deck, "",
          "Marker card deck (perception/marker_deck.proto) of sessions that "
          "read cards; empty: the built-in deck.");
ABSL_FLAG(std::string, port_file, "",
          "Write the first bound address's port to this file once serving (for "
          "scripts).");

namespace diverlink::server {

// Flags given on the command line; only those override the config file.
// (This abseil version keeps CommandLineFlag::IsSpecifiedOnCommandLine
// private.) "--noX" names the boolean flag X.
absl::flat_hash_set<std::string>& GivenFlags() {
  static auto* given = new absl::flat_hash_set<std::string>();
  return *given;
}

// Flags that a --flagfile or the environment sets never appear in argv,
// so they would be parsed and then silently not applied: refused instead.
absl::Status RecordGivenFlags(int argc, char** argv) {
  for (int i = 1; i < argc; ++i) {
    absl::string_view arg = argv[i];
    if (arg == "--") break;
    if (!absl::ConsumePrefix(&arg, "--")) absl::ConsumePrefix(&arg, "-");
    if (arg.size() == absl::string_view(argv[i]).size())
      continue;  // Not a flag.
    absl::string_view name = arg.substr(0, arg.find('='));
    if (name == "flagfile" || name == "fromenv" || name == "tryfromenv") {
      return absl::InvalidArgumentError(
          absl::StrCat("--", name,
                       " is not supported: give flags on the command line, "
                       "or settings in the --config file"));
    }
    if (absl::string_view negated = name;
        absl::FindCommandLineFlag(name) == nullptr &&
        absl::ConsumePrefix(&negated, "no")) {
      if (const absl::CommandLineFlag* flag =
              absl::FindCommandLineFlag(negated);
          flag != nullptr && flag->IsOfType<bool>()) {
        name = negated;
      }
    }
    GivenFlags().insert(std::string(name));
  }
  return absl::OkStatus();
}

bool Specified(absl::string_view name) {
  return GivenFlags().contains(std::string(name));
}

// Sets `field` from `flag` when the flag was given on the command line.
template <typename T, typename Field>
void OverrideIfGiven(const absl::Flag<T>& flag, Field& field) {
  if (Specified(absl::GetFlagReflectionHandle(flag).Name())) {
    field = absl::GetFlag(flag);
  }
}

absl::StatusOr<ServerOptions> OptionsFromFlags() {
  ServerOptions options;
  if (const std::string config = absl::GetFlag(FLAGS_config); !config.empty()) {
    if (absl::Status s = ApplyConfigFile(config, options); !s.ok()) return s;
  }
  if (Specified("listen")) options.listen = absl::GetFlag(FLAGS_listen);
  for (const std::string& entry : absl::GetFlag(FLAGS_grammar)) {
    std::vector<std::string> parts =
        absl::StrSplit(entry, absl::MaxSplits('=', 1));
    if (parts.size() != 2 || parts[0].empty() || parts[1].empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat("--grammar: \"", entry, "\" is not NAME=PATH"));
    }
    options.grammars.push_back({parts[0], parts[1]});
  }
  OverrideIfGiven(FLAGS_default_grammar, options.default_grammar);
  OverrideIfGiven(FLAGS_hold_frames, options.hold_frames);
  OverrideIfGiven(FLAGS_abandon_timeout, options.abandon_timeout);
  OverrideIfGiven(FLAGS_max_sessions, options.max_sessions);
  OverrideIfGiven(FLAGS_session_ttl, options.session_ttl);
  OverrideIfGiven(FLAGS_max_frame_bytes, options.max_frame_bytes);
  OverrideIfGiven(FLAGS_shutdown_grace, options.shutdown_grace);
  OverrideIfGiven(FLAGS_diver_model, options.diver_model);
  OverrideIfGiven(FLAGS_perception_threads, options.perception_threads);
  OverrideIfGiven(FLAGS_analysis_slots, options.analysis_slots);
  OverrideIfGiven(FLAGS_gesture_model, options.gesture_model);
  OverrideIfGiven(FLAGS_hand_colours, options.hand_colours);
  OverrideIfGiven(FLAGS_gesture_detector, options.gesture_detector);
  OverrideIfGiven(FLAGS_gesture_vote_frames, options.gesture_vote_frames);
  OverrideIfGiven(FLAGS_tls_cert, options.tls_cert_file);
  OverrideIfGiven(FLAGS_tls_key, options.tls_key_file);
  OverrideIfGiven(FLAGS_tls_client_ca, options.tls_client_ca_file);
  OverrideIfGiven(FLAGS_allow_insecure_remote, options.allow_insecure_remote);
  OverrideIfGiven(FLAGS_access_file, options.access_file);
  OverrideIfGiven(FLAGS_metrics_listen, options.metrics_listen);
  OverrideIfGiven(FLAGS_log_format, options.log_format);
  OverrideIfGiven(FLAGS_marker_deck, options.marker_deck);
  return options;
}

namespace {

int Run() {
  auto options = OptionsFromFlags();
  if (!options.ok()) {
    LOG_ERROR("diverlinkd: ", options.status().message());
    return 2;
  }
  SetLogFormat(options->log_format == "json" ? LogFormat::kJson
                                             : LogFormat::kText);
  // Block the shutdown signals in every thread (gRPC's included) so that
  // this thread alone receives them, with sigwait.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

  auto server = DiverLinkServer::Start(*options);
  if (!server.ok()) {
    LOG_ERROR("diverlinkd: ", server.status().message());
    return 1;
  }
  LOG_INFO("diverlinkd listening on ",
           absl::StrJoin((*server)->addresses(), ", "));
  if (!(*server)->metrics_address().empty()) {
    LOG_INFO("diverlinkd metrics on http://", (*server)->metrics_address(),
             "/metrics");
  }
  if (const std::string port_file = absl::GetFlag(FLAGS_port_file);
      !port_file.empty()) {
    const std::string& first = (*server)->addresses().front();
    std::ofstream(port_file) << first.substr(first.rfind(':') + 1) << "\n";
  }
  int received = 0;
  sigwait(&signals, &received);
  LOG_INFO("diverlinkd: received ", received == SIGINT ? "SIGINT" : "SIGTERM");
  (*server)->Shutdown();
  return 0;
}

}  // namespace

int RunMain() { return Run(); }

}  // namespace diverlink::server

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage(
      "diverlinkd: the diverlink perception server.\n"
      "Usage: diverlinkd [--config=FILE] [--listen=ADDR,...] [flags]");
  if (absl::Status s = diverlink::server::RecordGivenFlags(argc, argv);
      !s.ok()) {
    std::fprintf(stderr, "diverlinkd: %s\n", std::string(s.message()).c_str());
    return 2;
  }
  absl::ParseCommandLine(argc, argv);
  return diverlink::server::RunMain();
}
