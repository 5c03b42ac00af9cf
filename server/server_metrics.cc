// SPDX-License-Identifier: Apache-2.0

#include "server/server_metrics.h"

#include <sys/resource.h>
#include <unistd.h>

#include <cstdio>
#include <utility>

#include "absl/strings/ascii.h"
#include "common/proto_time.h"

namespace diverlink::server {
namespace {

double ResidentBytes() {
  std::FILE* statm = std::fopen("/proc/self/statm", "r");
  if (statm == nullptr) return 0;
  long size = 0, resident = 0;
  const int read = std::fscanf(statm, "%ld %ld", &size, &resident);
  std::fclose(statm);
  return read == 2 ? static_cast<double>(resident) *
                         static_cast<double>(sysconf(_SC_PAGESIZE))
                   : 0;
}

double CpuSeconds() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  auto seconds = [](const timeval& t) {
    return static_cast<double>(t.tv_sec) + static_cast<double>(t.tv_usec) / 1e6;
  };
  return seconds(usage.ru_utime) + seconds(usage.ru_stime);
}

constexpr char kStageHelp[] =
    "Time a frame spent in each stage, from its arrival (total) or in one "
    "pipeline stage.";
constexpr char kFramesProcessedHelp[] =
    "Results sent, by whether the frame was processed (ok) or refused "
    "(rejected).";
constexpr char kOpenedHelp[] = "Streams that opened a session, or resumed one.";

}  // namespace

ServerMetrics::ServerMetrics(std::function<SessionCounts()> sessions,
                             std::function<int()> awaiting_analysis)
    : active_streams_(
          registry_.AddGauge("diverlink_active_streams",
                             "StreamSession and WatchSession calls running.")),
      opened_new_(registry_.AddCounter("diverlink_sessions_opened_total",
                                       kOpenedHelp, {{"resumed", "false"}})),
      opened_resumed_(registry_.AddCounter("diverlink_sessions_opened_total",
                                           kOpenedHelp, {{"resumed", "true"}})),
      frames_received_(registry_.AddCounter(
          "diverlink_frames_received_total",
          "Frames taken off the streams, processed or dropped.")),
      processed_ok_(registry_.AddCounter("diverlink_frames_processed_total",
                                         kFramesProcessedHelp,
                                         {{"status", "ok"}})),
      processed_rejected_(
          registry_.AddCounter("diverlink_frames_processed_total",
                               kFramesProcessedHelp, {{"status", "rejected"}})),
      dropped_(registry_.AddCounter(
          "diverlink_frames_dropped_total",
          "Frames dropped unprocessed: a newer one was waiting, or the stream "
          "ended first.")),
      instructions_(registry_.AddCounter("diverlink_instructions_total",
                                         "Complete instructions decoded.")),
      frames_with_diver_(registry_.AddCounter(
          "diverlink_frames_with_diver_total",
          "Processed frames with at least one diver box.")),
      diver_confidence_(registry_.AddHistogram(
          "diverlink_diver_confidence", "Confidence of each diver box.",
          {0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0})) {
  static constexpr const char* kStages[] = {"total", "image_decode",
                                            "diver_detection",
                                            "gesture_recognition", "decoder"};
  for (size_t i = 0; i < stages_.size(); ++i) {
    stages_[i] =
        &registry_.AddHistogram("diverlink_stage_duration_seconds", kStageHelp,
                                LatencyBuckets(), {{"stage", kStages[i]}});
  }
  for (int kind = 1; kind < v1::DecoderEvent::Kind_ARRAYSIZE; ++kind) {
    events_[kind] = &registry_.AddCounter(
        "diverlink_decoder_events_total", "Decoder events, by kind.",
        {{"event", absl::AsciiStrToLower(v1::DecoderEvent::Kind_Name(
                       static_cast<v1::DecoderEvent::Kind>(kind)))}});
  }
  registry_.AddGaugeFunction(
      "diverlink_sessions", "Live sessions, by whether a stream is attached.",
      {{"state", "attached"}}, [sessions] { return sessions().attached; });
  registry_.AddGaugeFunction(
      "diverlink_sessions", "Live sessions, by whether a stream is attached.",
      {{"state", "detached"}}, [sessions] { return sessions().detached; });
  registry_.AddGaugeFunction(
      "diverlink_frames_awaiting_analysis",
      "Frames waiting for an analysis slot (server setting analysis_slots).",
      {}, [awaiting_analysis] { return awaiting_analysis(); });
  registry_
      .AddGauge("diverlink_build_info", "The server's version.",
                {{"version", DIVERLINK_VERSION}})
      .Set(1);
  registry_.AddGaugeFunction("process_resident_memory_bytes",
                             "Resident memory size in bytes.", {},
                             ResidentBytes);
  registry_.AddCounterFunction("process_cpu_seconds_total",
                               "User and system CPU time spent in seconds.", {},
                               CpuSeconds);
}

void ServerMetrics::RecordResult(const v1::FrameResult& result) {
  dropped_.Increment(result.dropped_frames());
  if (result.status().code() != 0) {
    processed_rejected_.Increment();
    return;
  }
  processed_ok_.Increment();
  const v1::Timings& t = result.timings();
  // A stage that did not run (no image, no recognizer) leaves its field
  // unset and is not observed.
  const std::pair<bool, const google::protobuf::Duration*> durations[] = {
      {t.has_total(), &t.total()},
      {t.has_image_decode(), &t.image_decode()},
      {t.has_diver_detection(), &t.diver_detection()},
      {t.has_gesture_recognition(), &t.gesture_recognition()},
      {t.has_decoder(), &t.decoder()}};
  for (size_t i = 0; i < stages_.size(); ++i) {
    if (durations[i].first) {
      stages_[i]->Observe(
          absl::ToDoubleSeconds(FromProto(*durations[i].second)));
    }
  }
  bool diver = false;
  for (const v1::DiverDetection& d : result.divers()) {
    diver_confidence_.Observe(d.confidence());
    diver = diver || d.object_class() == v1::DiverDetection::DIVER;
  }
  if (diver) frames_with_diver_.Increment();
  for (const v1::DecoderEvent& e : result.events()) {
    if (e.kind() > 0 && e.kind() < v1::DecoderEvent::Kind_ARRAYSIZE) {
      events_[e.kind()]->Increment();
    }
  }
  if (result.has_instruction()) instructions_.Increment();
}

}  // namespace diverlink::server
