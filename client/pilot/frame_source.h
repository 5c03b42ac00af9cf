// SPDX-License-Identifier: Apache-2.0
//
// Where the pilot's frames come from: a V4L2 camera ("device:N"), a video
// file ("file:PATH") or a folder of images ("dir:PATH", in the order of the
// number in their names). Files and folders play in real time, so the
// robot sees them as it would have seen the dive. The sim's camera is
// sim_world.h.
//
// Not thread-safe: one reader.

#ifndef DIVERLINK_CLIENT_PILOT_FRAME_SOURCE_H_
#define DIVERLINK_CLIENT_PILOT_FRAME_SOURCE_H_

#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "opencv2/core.hpp"

namespace diverlink::pilot {

struct CapturedFrame {
  cv::Mat bgr;      // 8-bit BGR.
  absl::Time time;  // Capture time.
};

class FrameSource {
 public:
  virtual ~FrameSource() = default;
  // The next frame. OUT_OF_RANGE at the end of a file or folder;
  // DATA_LOSS for one unreadable image of a folder (the next call goes on
  // with the following one); UNAVAILABLE when a camera stops delivering.
  // A recording plays in real time as its camera delivered it: a frame
  // whose successor is already due when asked for is skipped, as a live
  // camera's driver overwrites what nobody read.
  virtual absl::StatusOr<CapturedFrame> Next() = 0;
  // Frames of a recording skipped so far because the pilot was behind.
  virtual int64_t skipped() const { return 0; }
};

// Opens "device:N", "file:PATH" or "dir:PATH". `fps` times the frames of a
// folder (from now). NOT_FOUND naming the device, file or folder when it
// cannot be opened (a folder without images included); INVALID_ARGUMENT
// for another spelling.
absl::StatusOr<std::unique_ptr<FrameSource>> OpenFrameSource(
    const std::string& source, double fps);

// The images of `dir` (by extension: jpg, jpeg, png, bmp, tif, tiff, ppm,
// pgm), ordered by the number their name holds ("frame9" before
// "frame10"), then by name.
absl::StatusOr<std::vector<std::string>> ListImages(const std::string& dir);

}  // namespace diverlink::pilot

#endif  // DIVERLINK_CLIENT_PILOT_FRAME_SOURCE_H_
