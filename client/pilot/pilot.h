// SPDX-License-Identifier: Apache-2.0
//
// The pilot's runtime around the controller: frames are resized,
// JPEG-encoded and streamed over one session (session_link.h); results go
// to the controller; commands go out on the link at the control rate, from
// their own thread, whatever the camera does; SNAP saves frames; every
// instruction, change of task and link event is logged as a JSON line.

#ifndef DIVERLINK_CLIENT_PILOT_PILOT_H_
#define DIVERLINK_CLIENT_PILOT_PILOT_H_

#include <atomic>
#include <cstdio>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/time/time.h"
#include "client/frame_source.h"
#include "client/pilot/aqua_link.h"
#include "client/pilot/controller.h"
#include "client/pilot/executor.h"
#include "client/pilot/pilot_config.pb.h"
#include "client/pilot/session_link.h"
#include "client/results_log.h"
#include "common/mutex.h"
#include "diverlink/v1/diverlink.pb.h"

namespace diverlink::pilot {

// Resizes (when the config sets a size) and JPEG-encodes `image` into
// `frame`, reusing `scratch` between calls.
void EncodeFrame(const cv::Mat& image, const CameraConfig& camera,
                 uint64_t sequence, absl::Time capture_time,
                 std::vector<unsigned char>& scratch, v1::Frame& frame);

// JSON lines to a file (when a path is given) and standard error.
// Thread-safe.
class PilotLog : public InstructionExecutor::Listener {
 public:
  // Empty path: standard error only. UNAVAILABLE naming a file it cannot
  // open for appending.
  static absl::StatusOr<std::unique_ptr<PilotLog>> Open(const std::string& path,
                                                        bool quiet = false);
  ~PilotLog() override;

  // One event: {"time": ..., "event": kind, ...fields}; `fields` is the
  // rest of the JSON object, already encoded ("" for none).
  void Event(absl::Time time, const std::string& kind,
             const std::string& fields);
  // An event whose one field is "error": the status's message.
  void Failure(absl::Time time, const std::string& kind,
               const absl::Status& error);

  void OnInstruction(absl::Time time, const v1::Instruction& in,
                     const absl::Status& outcome) override;
  void OnActivity(absl::Time time, const Activity& activity) override;
  void OnParameter(absl::Time time, int number, const std::string& setting,
                   double value) override;

 private:
  PilotLog(std::FILE* file, bool quiet) : file_(file), quiet_(quiet) {}
  Mutex mu_;
  std::FILE* file_;
  bool quiet_;
};

// Saves the frames of SNAP activities into the config's directory, at most
// one per interval, as frame-<UTC capture time>-<sequence>.jpg (e.g.
// frame-20261222T101502.300Z-42.jpg), so that runs never overwrite each
// other's. Not thread-safe.
class Snapshotter {
 public:
  Snapshotter(std::string directory, PilotLog* log)
      : directory_(std::move(directory)), log_(log) {}
  // Saves `jpeg` (frame `sequence`) when `activity` snaps and the interval
  // since the last save has passed; returns whether it saved.
  bool Offer(const Activity& activity, double interval_s, absl::Time time,
             uint64_t sequence, const std::string& jpeg);
  int saved() const { return saved_; }

 private:
  std::string directory_;
  PilotLog* log_;
  absl::Time last_ = absl::InfinitePast();
  int saved_ = 0;
};

// What a live run did, for its closing line.
struct LiveSummary {
  int frames = 0;              // Frames streamed.
  int results = 0;             // Results that came back.
  int with_diver = 0;          // Results with a diver box.
  int64_t camera_skipped = 0;  // Recording frames skipped while behind.
  double mean_server_ms = 0;   // The server's mean timings.total.
  std::vector<std::string> instructions;  // Decoded, in order.
};

// Runs the pilot on live frames until `source` ends (OUT_OF_RANGE) or
// `stop` is set: this thread captures and streams, a second one ticks the
// controller at the control rate and sends each command on `link`.
// `controller_mu` guards `controller` between the two (the session link's
// callbacks must take it too). Each result also goes to `results` when
// given, under the camera source's name and the frame's index in it.
// Returns the source's error when it fails for good.
absl::StatusOr<LiveSummary> RunLive(const PilotConfig& config,
                                    client::FrameSource& source,
                                    SessionLink& session,
                                    Controller& controller,
                                    Mutex& controller_mu, AquaLink& link,
                                    PilotLog& log, client::ResultsLog* results,
                                    const std::atomic<bool>& stop);

// The summary as one line of text.
std::string LiveSummaryText(const LiveSummary& summary);

}  // namespace diverlink::pilot

#endif  // DIVERLINK_CLIENT_PILOT_PILOT_H_
