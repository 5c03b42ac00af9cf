// SPDX-License-Identifier: Apache-2.0
//
// diverlink-batch's work on one recording: every frame of a video file or
// image folder, encoded as the pilot encodes its camera (pilot.h's
// EncodeFrame, the config's size and JPEG quality), streamed through a
// fresh session opened as the pilot opens its own (the config's pipelines
// and decoder settings), as fast as the server answers; each result written
// as a JSON line (client/results_log.h); the session closed at the end.
//
// The frames keep the recording's own capture-time spacing, so the
// server's trackers and decoder see what they saw when the pilot played the
// recording in real time, and the results match a live run's frame by
// frame.

#ifndef DIVERLINK_CLIENT_BATCH_BATCH_H_
#define DIVERLINK_CLIENT_BATCH_BATCH_H_

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "client/pilot/pilot_config.pb.h"
#include "client/results_log.h"
#include "diverlink/v1/diverlink.grpc.pb.h"

namespace diverlink::batch {

// A recording as named on the command line ("dive.mp4", "frames/",
// "file:dive.mp4", "dir:frames") in OpenFrameSource's spelling: "file:PATH"
// for a file, "dir:PATH" for a folder. NOT_FOUND naming a path that does not
// exist; INVALID_ARGUMENT for a source that is no recording (device:,
// sim:).
absl::StatusOr<std::string> RecordingSource(const std::string& argument);

// The session id for the `n`-th recording (from 1):
// "<prefix>-<the source's last path component, [A-Za-z0-9._-] only>-<n>",
// at most 128 characters (the API's limit).
std::string SessionIdFor(absl::string_view prefix, absl::string_view source,
                         int n);

struct ReprocessOptions {
  std::string session_id;
  // Frames sent and not yet answered, at most. More than the server's
  // frame_queue_size (1 by default) can make it drop frames, which fails
  // the recording: it answers a frame before it takes the next one off its
  // queue, so a client that sends on each answer can find the queue still
  // full. Within the queue's size, more keep the server busy while this
  // side encodes.
  int window = 1;
  // Told of the recording's length (when known) before the first frame,
  // of the frames answered so far (the last answered frame's index + 1)
  // after each result, and of warnings (an unreadable image).
  std::function<void(std::optional<int64_t> total)> on_start;
  std::function<void(int64_t done)> on_progress;
  std::function<void(const std::string& warning)> on_warning;
};

// What one recording gave, also when it failed part way.
struct RecordingSummary {
  int64_t frames = 0;      // Frames sent.
  int64_t results = 0;     // Results written.
  int64_t with_diver = 0;  // Results with a diver.
  int64_t unreadable = 0;  // Images of a folder that could not be decoded.
  std::vector<std::string> instructions;  // Decoded, as text, in order.
};

// Re-processes `source` (RecordingSource's spelling) on `stub` with the
// pilot settings `config`. Fails naming the frame (its index
// in the recording) for a stream that breaks, a result that says the
// server dropped frames (too large a window), a frame the server rejected,
// or a results file that cannot be written; the session is closed whatever
// happened, and `summary` holds what was done.
absl::Status Reprocess(v1::DiverLink::Stub& stub,
                       const pilot::PilotConfig& config,
                       const std::string& source,
                       const ReprocessOptions& options,
                       client::ResultsLog& results, RecordingSummary& summary);

// "80 frames, 80 results, diver in 74, instructions [STOP HOVER 5s GO]"
// (and the unreadable images, when there were any).
std::string SummaryText(const RecordingSummary& summary);

}  // namespace diverlink::batch

#endif  // DIVERLINK_CLIENT_BATCH_BATCH_H_
