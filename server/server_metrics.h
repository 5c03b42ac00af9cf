// SPDX-License-Identifier: Apache-2.0
//
// What diverlinkd counts for Prometheus (docs/deploy.md lists every
// series): sessions, streams, frames in, out and dropped, each stage's
// latency, decoder events, instructions and the detector's confidence. The
// service records into it; the metrics endpoint renders it.
//
// Thread-safe.

#ifndef DIVERLINK_SERVER_SERVER_METRICS_H_
#define DIVERLINK_SERVER_SERVER_METRICS_H_

#include <array>
#include <functional>

#include "diverlink/v1/diverlink.pb.h"
#include "server/metrics.h"

namespace diverlink::server {

class ServerMetrics {
 public:
  struct SessionCounts {
    int attached = 0;
    int detached = 0;
  };

  // At each render, `sessions` counts the live sessions and
  // `awaiting_analysis` the frames waiting for an analysis slot.
  ServerMetrics(std::function<SessionCounts()> sessions,
                std::function<int()> awaiting_analysis);

  ServerMetrics(const ServerMetrics&) = delete;
  ServerMetrics& operator=(const ServerMetrics&) = delete;

  // A StreamSession or WatchSession call began or ended.
  void StreamStarted() { active_streams_.Add(1); }
  void StreamEnded() { active_streams_.Add(-1); }
  void SessionOpened(bool resumed) {
    (resumed ? opened_resumed_ : opened_new_).Increment();
  }
  // A frame came off the wire (processed later, or dropped).
  void FrameReceived() { frames_received_.Increment(); }
  // A result is about to be sent.
  void RecordResult(const v1::FrameResult& result);
  // Frames taken off the wire that no result will report (a stream that
  // ended with frames waiting).
  void FramesDropped(uint32_t n) { dropped_.Increment(n); }

  // The text exposition of every series.
  std::string Render() const { return registry_.Render(); }

 private:
  MetricsRegistry registry_;
  Gauge& active_streams_;
  Counter& opened_new_;
  Counter& opened_resumed_;
  Counter& frames_received_;
  Counter& processed_ok_;
  Counter& processed_rejected_;
  Counter& dropped_;
  Counter& instructions_;
  Counter& frames_with_diver_;
  Histogram& diver_confidence_;
  // By Timings field: total, image_decode, diver_detection,
  // gesture_recognition, decoder.
  std::array<Histogram*, 5> stages_;
  // By DecoderEvent::Kind (index 0, unspecified, unused).
  std::array<Counter*, v1::DecoderEvent::Kind_ARRAYSIZE> events_{};
};

}  // namespace diverlink::server

#endif  // DIVERLINK_SERVER_SERVER_METRICS_H_
