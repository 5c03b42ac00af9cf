// SPDX-License-Identifier: Apache-2.0
//
// diverlink-batch: re-processes recorded missions (video files, image
// folders) through a diverlinkd, as the pilot would have streamed them,
// and writes every result as a JSON line, so that a lab can re-score old
// footage with new models.
//
//   diverlink-batch [--config=PILOT_CONFIG] [--server=HOST:PORT]
//                   [--tls_ca=... --token_file=...] --out=RESULTS.jsonl
//                   [--session_prefix=batch] [--window=1] RECORDING...
//
// Exit status: 0 every recording re-processed; 1 some recording failed
// (the others still ran); 2 nothing ran (bad flags or config, --out not
// writable, the server not reachable).

#include <unistd.h>

#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "client/batch/batch.h"
#include "client/batch/progress.h"
#include "client/connection.h"
#include "client/connection_flags.h"
#include "client/pilot/config.h"
#include "client/pilot/session_link.h"
#include "client/results_log.h"
#include "grpcpp/grpcpp.h"

ABSL_FLAG(std::string, config, "",
          "Pilot config file (client/pilot/pilot_config.proto): its server "
          "link (address, pipelines, decoder, TLS, token) and camera (size, "
          "JPEG quality) are used, so that a re-run sees what the pilot "
          "sent.");
ABSL_FLAG(std::string, server, "", "diverlinkd address; overrides the config.");
ABSL_FLAG(std::string, out, "",
          "Results file: one JSON line per frame result (replaced).");
ABSL_FLAG(std::string, session_prefix, "batch",
          "Sessions are named PREFIX-RECORDING-N.");
ABSL_FLAG(int, window, 1,
          "Frames in flight at most; no more than the server's "
          "frame_queue_size (default 1), or it drops frames and the run "
          "fails.");
ABSL_FLAG(absl::Duration, connect_timeout, absl::Seconds(10),
          "How long to wait for the server before giving up.");

namespace diverlink::batch {
namespace {

constexpr int kRecordingFailed = 1;
constexpr int kNothingRan = 2;

int Fail(int code, const std::string& message) {
  std::fprintf(stderr, "diverlink-batch: %s\n", message.c_str());
  return code;
}

int Run(const std::vector<std::string>& recordings) {
  if (absl::GetFlag(FLAGS_out).empty()) {
    return Fail(kNothingRan, "--out=RESULTS.jsonl is required");
  }
  if (recordings.empty()) {
    return Fail(kNothingRan,
                "no recording given: name video files or image folders");
  }
  if (absl::GetFlag(FLAGS_window) < 1) {
    return Fail(kNothingRan, "--window must be at least 1");
  }
  absl::StatusOr<pilot::PilotConfig> config =
      absl::GetFlag(FLAGS_config).empty()
          ? absl::StatusOr<pilot::PilotConfig>(pilot::DefaultPilotConfig())
          : pilot::LoadPilotConfig(absl::GetFlag(FLAGS_config));
  if (!config.ok()) return Fail(kNothingRan, config.status().ToString());
  if (!absl::GetFlag(FLAGS_server).empty()) {
    config->mutable_server()->set_address(absl::GetFlag(FLAGS_server));
  }
  if (absl::Status s = pilot::ValidatePilotConfig(*config); !s.ok()) {
    return Fail(kNothingRan, s.ToString());
  }
  // Before any session: a run whose results could not be kept is wasted.
  auto results = client::ResultsLog::Create(absl::GetFlag(FLAGS_out));
  if (!results.ok()) return Fail(kNothingRan, results.status().ToString());

  const std::string& address = config->server().address();
  auto channel = client::OpenChannel(
      client::WithConnectionFlags(pilot::ConnectionFor(config->server())));
  if (!channel.ok()) return Fail(kNothingRan, channel.status().ToString());
  if (!(*channel)->WaitForConnected(absl::ToChronoTime(
          absl::Now() + absl::GetFlag(FLAGS_connect_timeout)))) {
    return Fail(
        kNothingRan,
        absl::StrCat("cannot reach diverlinkd at ", address, " within ",
                     absl::FormatDuration(absl::GetFlag(FLAGS_connect_timeout)),
                     " (is it running? do the TLS settings match?)"));
  }
  auto stub = v1::DiverLink::NewStub(*channel);

  const bool tty = isatty(STDERR_FILENO) == 1;
  struct Outcome {
    std::string recording;
    RecordingSummary summary;
    absl::Status status;
  };
  std::vector<Outcome> outcomes;
  for (size_t i = 0; i < recordings.size(); ++i) {
    Outcome& outcome = outcomes.emplace_back();
    outcome.recording = recordings[i];
    absl::StatusOr<std::string> source = RecordingSource(recordings[i]);
    if (!source.ok()) {
      outcome.status = source.status();
    } else {
      std::unique_ptr<Progress> progress;
      int64_t done = 0;
      ReprocessOptions options;
      options.session_id = SessionIdFor(absl::GetFlag(FLAGS_session_prefix),
                                        *source, static_cast<int>(i) + 1);
      options.window = absl::GetFlag(FLAGS_window);
      options.on_start = [&](std::optional<int64_t> total) {
        progress =
            std::make_unique<Progress>(recordings[i], total, tty, absl::Now());
      };
      options.on_progress = [&](int64_t frames) {
        done = frames;
        std::fputs(progress->Update(done, absl::Now()).c_str(), stderr);
      };
      options.on_warning = [&](const std::string& warning) {
        // On a terminal, below the bar rather than through it.
        std::fprintf(stderr, "%sdiverlink-batch: %s: %s\n", tty ? "\n" : "",
                     recordings[i].c_str(), warning.c_str());
      };
      outcome.status = Reprocess(*stub, *config, *source, options, **results,
                                 outcome.summary);
      if (progress != nullptr) {
        std::fputs(progress->Finish(done, absl::Now()).c_str(), stderr);
      }
    }
    if (!outcome.status.ok()) {
      std::fprintf(stderr, "diverlink-batch: %s: %s\n", recordings[i].c_str(),
                   std::string(outcome.status.message()).c_str());
    }
  }

  int failed = 0;
  for (const Outcome& o : outcomes) {
    if (o.status.ok()) {
      std::printf("%s: %s\n", o.recording.c_str(),
                  SummaryText(o.summary).c_str());
    } else {
      ++failed;
      std::printf("%s: FAILED (%s); %s\n", o.recording.c_str(),
                  std::string(o.status.message()).c_str(),
                  SummaryText(o.summary).c_str());
    }
  }
  std::printf("%zu of %zu recordings re-processed; results in %s\n",
              outcomes.size() - failed, outcomes.size(),
              absl::GetFlag(FLAGS_out).c_str());
  return failed == 0 ? 0 : kRecordingFailed;
}

}  // namespace
}  // namespace diverlink::batch

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage(
      "Re-processes recorded missions (video files, image folders) through "
      "diverlinkd and writes the results as JSON lines.\n"
      "  diverlink-batch [--config=PILOT_CONFIG] [--server=HOST:PORT] "
      "--out=RESULTS.jsonl [--session_prefix=batch] [--window=1] "
      "RECORDING...");
  std::vector<char*> positional = absl::ParseCommandLine(argc, argv);
  const std::vector<std::string> recordings(positional.begin() + 1,
                                            positional.end());
  return diverlink::batch::Run(recordings);
}
