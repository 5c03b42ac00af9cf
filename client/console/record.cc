// SPDX-License-Identifier: Apache-2.0

#include "client/console/record.h"

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "client/console/view.h"
#include "opencv2/imgcodecs.hpp"
#include "opencv2/imgproc.hpp"

namespace diverlink::console {
namespace {

// BGR.
const cv::Scalar kDiverColour(60, 220, 60);
const cv::Scalar kPredictedColour(0, 200, 255);
const cv::Scalar kLeftHandColour(255, 160, 0);
const cv::Scalar kRightHandColour(220, 60, 255);
const cv::Scalar kTextColour(255, 255, 255);
const cv::Scalar kInstructionColour(0, 255, 255);
const cv::Scalar kErrorColour(60, 60, 255);
constexpr int kFont = cv::FONT_HERSHEY_SIMPLEX;

struct Pen {
  double scale;  // Font scale.
  int line;      // Line height in pixels.
};

Pen PenFor(const cv::Mat& image) {
  const double scale = std::max(0.35, image.cols / 1100.0);
  return Pen{scale, static_cast<int>(std::lround(scale * 30))};
}

// Text on a dark backing, so it reads over bright water and sand.
void Label(cv::Mat& image, const std::string& text, cv::Point origin,
           const cv::Scalar& colour, const Pen& pen) {
  int baseline = 0;
  const cv::Size size = cv::getTextSize(text, kFont, pen.scale, 1, &baseline);
  // Kept inside the image where it fits (a very flat image clips it).
  origin.x = std::clamp(origin.x, 0, std::max(0, image.cols - size.width));
  origin.y = std::clamp(origin.y, size.height,
                        std::max(size.height, image.rows - baseline));
  cv::rectangle(image,
                cv::Rect(origin.x - 2, origin.y - size.height - 2,
                         size.width + 4, size.height + baseline + 4),
                cv::Scalar(0, 0, 0), cv::FILLED);
  cv::putText(image, text, origin, kFont, pen.scale, colour, 1, cv::LINE_AA);
}

cv::Rect Place(const v1::BoundingBox& b, const cv::Mat& image) {
  const cv::Point top_left(static_cast<int>(b.x_min() * image.cols),
                           static_cast<int>(b.y_min() * image.rows));
  const cv::Point bottom_right(static_cast<int>(b.x_max() * image.cols),
                               static_cast<int>(b.y_max() * image.rows));
  return cv::Rect(top_left, bottom_right);
}

std::string DecoderText(const v1::DecoderState& d) {
  std::vector<std::string> tokens;
  for (const v1::InstructionToken& t : d.accepted_tokens()) {
    tokens.push_back(TokenText(t));
  }
  return absl::StrCat(d.state(), tokens.empty() ? "" : ": ",
                      absl::StrJoin(tokens, " "));
}

}  // namespace

void Annotate(const v1::FrameResult& result, absl::string_view last_instruction,
              cv::Mat& image) {
  const Pen pen = PenFor(image);
  const int thickness = std::max(1, image.cols / 320);
  for (const v1::DiverDetection& d : result.divers()) {
    const cv::Rect box = Place(d.normalized_box(), image);
    const cv::Scalar& colour = d.source() == v1::DETECTION_SOURCE_TRACKER
                                   ? kPredictedColour
                                   : kDiverColour;
    cv::rectangle(image, box, colour, thickness);
    Label(image,
          absl::StrFormat(
              "%s #%u %.2f",
              d.object_class() == v1::DiverDetection::ROBOT ? "robot" : "diver",
              d.track_id(), d.confidence()),
          cv::Point(box.x, box.y - 4), colour, pen);
  }
  for (const v1::HandDetection& h : result.hands()) {
    const cv::Rect box = Place(h.normalized_box(), image);
    const bool left = h.side() == v1::HAND_SIDE_LEFT;
    const cv::Scalar& colour = left ? kLeftHandColour : kRightHandColour;
    cv::rectangle(image, box, colour, thickness);
    Label(image, absl::StrCat(left ? "L " : "R ", GestureName(h.gesture())),
          cv::Point(box.x, box.y + box.height + pen.line), colour, pen);
  }

  // Top: the frame; bottom: the decoder, the held token's bar and the
  // last instruction.
  Label(image,
        absl::StrFormat("frame %d  %dx%d", result.sequence(),
                        result.image_width(), result.image_height()),
        cv::Point(4, pen.line), kTextColour, pen);
  if (result.status().code() != 0) {
    Label(image, absl::StrCat("rejected: ", result.status().message()),
          cv::Point(4, 2 * pen.line), kErrorColour, pen);
  }
  const v1::DecoderState& d = result.decoder();
  int y = image.rows - 3 * pen.line + pen.line / 2;
  Label(image, DecoderText(d), cv::Point(4, y), kTextColour, pen);
  y += pen.line;
  if (d.has_held_token() && d.hold_frames() > 0) {
    const std::string held =
        absl::StrFormat("holding %s %u/%u", TokenText(d.held_token()),
                        d.held_frames(), d.hold_frames());
    Label(image, held, cv::Point(4, y), kTextColour, pen);
    int baseline = 0;
    const int text_width =
        cv::getTextSize(held, kFont, pen.scale, 1, &baseline).width;
    const cv::Rect bar(text_width + 12, y - pen.line / 2 - 2, image.cols / 4,
                       pen.line / 2);
    const int filled = static_cast<int>(
        bar.width * std::min(d.held_frames(), d.hold_frames()) /
        d.hold_frames());
    cv::rectangle(image, bar, kTextColour, 1);
    cv::rectangle(image, cv::Rect(bar.x, bar.y, filled, bar.height),
                  d.held_token_valid() ? kDiverColour : kErrorColour,
                  cv::FILLED);
  }
  y += pen.line;
  if (result.has_instruction()) {
    Label(image, absl::StrCat("INSTRUCTION ", result.instruction().text()),
          cv::Point(4, y), kInstructionColour, pen);
  } else if (!last_instruction.empty()) {
    Label(image, absl::StrCat("last: ", last_instruction), cv::Point(4, y),
          kTextColour, pen);
  }
}

absl::StatusOr<std::unique_ptr<VideoRecorder>> VideoRecorder::Create(
    std::string path, double fps) {
  int fourcc;
  if (absl::EndsWithIgnoreCase(path, ".avi")) {
    fourcc = cv::VideoWriter::fourcc('M', 'J', 'P', 'G');
  } else if (absl::EndsWithIgnoreCase(path, ".mp4")) {
    fourcc = cv::VideoWriter::fourcc('m', 'p', '4', 'v');
  } else {
    return absl::InvalidArgumentError(
        absl::StrCat("record file \"", path, "\": name a .avi or .mp4 file"));
  }
  if (!(fps > 0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("record frame rate ", fps, ": must be positive"));
  }
  // Fail now rather than at the first preview, maybe minutes in.
  if (!std::ofstream(path, std::ios::binary | std::ios::trunc)) {
    const int error = errno;
    const std::string message =
        absl::StrCat("record file \"", path, "\": ", std::strerror(error));
    return error == EACCES ? absl::PermissionDeniedError(message)
                           : absl::NotFoundError(message);
  }
  return std::unique_ptr<VideoRecorder>(
      new VideoRecorder(std::move(path), fourcc, fps));
}

absl::Status VideoRecorder::Add(const std::string& preview_jpeg,
                                const v1::FrameResult& result,
                                absl::string_view last_instruction) {
  const std::vector<uchar> bytes(preview_jpeg.begin(), preview_jpeg.end());
  const cv::Mat preview = cv::imdecode(bytes, cv::IMREAD_COLOR);
  if (preview.empty()) {
    return absl::DataLossError(
        absl::StrCat("preview of frame ", result.sequence(),
                     ": not a JPEG image (", preview_jpeg.size(), " bytes)"));
  }
  if (!writer_.isOpened()) {
    const double scale =
        std::max(1.0, static_cast<double>(kMinWidth) / preview.cols);
    size_ = cv::Size(static_cast<int>(std::lround(preview.cols * scale)),
                     static_cast<int>(std::lround(preview.rows * scale)));
    if (!writer_.open(path_, fourcc_, fps_, size_)) {
      return absl::InternalError(
          absl::StrCat("record file \"", path_, "\": OpenCV could not open a ",
                       size_.width, "x", size_.height, " video for writing"));
    }
  }
  if (preview.size() == size_) {
    preview.copyTo(canvas_);
  } else {
    cv::resize(preview, canvas_, size_, 0, 0, cv::INTER_LINEAR);
  }
  Annotate(result, last_instruction, canvas_);
  writer_.write(canvas_);
  ++frames_;
  return absl::OkStatus();
}

void VideoRecorder::Close() {
  if (writer_.isOpened()) writer_.release();
  if (frames_ == 0) {
    std::error_code ignored;
    std::filesystem::remove(path_, ignored);
  }
}

}  // namespace diverlink::console
