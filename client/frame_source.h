// SPDX-License-Identifier: Apache-2.0
//
// Where frames come from: a V4L2 camera ("device:N"), a video file
// ("file:PATH") or a folder of images ("dir:PATH", in the order of the
// number in their names). The pilot plays recordings in real time, so the
// robot sees them as it would have seen the dive; diverlink-batch reads
// every frame as fast as it can, stamped with the recording's own timing,
// so that both send the server the same frames at the same capture-time
// spacing. The sim's camera is client/pilot/sim_world.h.
//
// Not thread-safe: one reader.

#ifndef DIVERLINK_CLIENT_FRAME_SOURCE_H_
#define DIVERLINK_CLIENT_FRAME_SOURCE_H_

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "opencv2/core.hpp"

namespace diverlink::client {

struct CapturedFrame {
  cv::Mat bgr;      // 8-bit BGR.
  absl::Time time;  // Capture time.
  // The frame's place in its recording, from 0. Skipped frames (and an
  // unreadable image of a folder) keep their numbers, so they show as gaps.
  // A camera counts the frames it delivered.
  int64_t index = 0;
};

// How a recording (file:, dir:) plays. A camera delivers at its own rate
// either way.
enum class Pacing {
  // As its camera delivered it: each frame waits until it is due, and a
  // frame whose successor is already due when asked for is skipped, as a
  // live camera's driver overwrites what nobody read (the pilot).
  kRealTime,
  // Every frame, at once, stamped the recording's start + its own time (a
  // video's timestamps, a folder's i / fps) as in real time (re-processing).
  kAsFastAsRead,
};

class FrameSource {
 public:
  virtual ~FrameSource() = default;
  // The next frame. OUT_OF_RANGE at the end of a file or folder;
  // DATA_LOSS for one unreadable image of a folder (the next call goes on
  // with the following one); UNAVAILABLE when a camera stops delivering.
  virtual absl::StatusOr<CapturedFrame> Next() = 0;
  // Frames of a recording skipped so far because the reader was behind
  // (always 0 as fast as read).
  virtual int64_t skipped() const { return 0; }
  // How many frames the recording holds: a folder's images, a video's
  // frame count when its header says; nullopt for a camera.
  virtual std::optional<int64_t> frame_count() const { return std::nullopt; }
};

// Opens "device:N", "file:PATH" or "dir:PATH". `fps` times the frames of a
// folder (from now). NOT_FOUND naming the device, file or folder when it
// cannot be opened (a folder without images included); INVALID_ARGUMENT
// for another spelling.
absl::StatusOr<std::unique_ptr<FrameSource>> OpenFrameSource(
    const std::string& source, double fps, Pacing pacing = Pacing::kRealTime);

// The images of `dir` (by extension: jpg, jpeg, png, bmp, tif, tiff, ppm,
// pgm), ordered by the number their name holds ("frame9" before
// "frame10"), then by name.
absl::StatusOr<std::vector<std::string>> ListImages(const std::string& dir);

}  // namespace diverlink::client

#endif  // DIVERLINK_CLIENT_FRAME_SOURCE_H_
