// SPDX-License-Identifier: Apache-2.0
//
// The console's --record: the previews a watch asks for, with what the
// server saw drawn on them (diver boxes and tracks, hands and their
// gestures, the decoder's state with the held token's progress, the last
// instruction), written as a video the operator can replay or share.
//
// Not thread-safe.

#ifndef DIVERLINK_CLIENT_CONSOLE_RECORD_H_
#define DIVERLINK_CLIENT_CONSOLE_RECORD_H_

#include <memory>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "diverlink/v1/diverlink.pb.h"
#include "opencv2/core.hpp"
#include "opencv2/videoio.hpp"

namespace diverlink::console {

// Draws `result` on `image`, a picture of the result's frame at any scale
// (boxes are placed from their normalised coordinates).
void Annotate(const v1::FrameResult& result, absl::string_view last_instruction,
              cv::Mat& image);

class VideoRecorder {
 public:
  // Frames are at least this wide, so the labels stay legible on small
  // previews.
  static constexpr int kMinWidth = 640;

  // A recorder writing `path` (.avi: Motion JPEG, .mp4: MPEG-4) at `fps`.
  // INVALID_ARGUMENT for another extension or fps <= 0; PERMISSION_DENIED
  // or NOT_FOUND when the file cannot be created.
  static absl::StatusOr<std::unique_ptr<VideoRecorder>> Create(std::string path,
                                                               double fps);

  VideoRecorder(const VideoRecorder&) = delete;
  VideoRecorder& operator=(const VideoRecorder&) = delete;
  ~VideoRecorder() { Close(); }

  // Decodes `preview_jpeg`, draws `result` on it and appends it. The first
  // frame fixes the video's size; later ones are scaled to it. DATA_LOSS
  // for a preview that does not decode (nothing is written), INTERNAL when
  // the video cannot be opened.
  absl::Status Add(const std::string& preview_jpeg,
                   const v1::FrameResult& result,
                   absl::string_view last_instruction);

  int frames() const { return frames_; }
  const std::string& path() const { return path_; }

  // Finishes the file; a recording without frames removes it. Idempotent.
  void Close();

 private:
  VideoRecorder(std::string path, int fourcc, double fps)
      : path_(std::move(path)), fourcc_(fourcc), fps_(fps) {}

  const std::string path_;
  const int fourcc_;
  const double fps_;
  cv::VideoWriter writer_;
  cv::Size size_;
  cv::Mat canvas_;
  int frames_ = 0;
};

}  // namespace diverlink::console

#endif  // DIVERLINK_CLIENT_CONSOLE_RECORD_H_
