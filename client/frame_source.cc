// SPDX-License-Identifier: Apache-2.0

#include "client/frame_source.h"

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <optional>
#include <utility>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "common/clock.h"
#include "opencv2/imgcodecs.hpp"
#include "opencv2/videoio.hpp"

namespace diverlink::client {
namespace {

namespace fs = std::filesystem;

// The digits of a file name's stem as one number ("img_0042" -> 42).
std::optional<unsigned long long> NumberIn(const std::string& stem) {
  std::string digits;
  for (char c : stem) {
    if (std::isdigit(static_cast<unsigned char>(c))) digits += c;
  }
  unsigned long long n;
  if (digits.empty() || digits.size() > 18 || !absl::SimpleAtoi(digits, &n)) {
    return std::nullopt;
  }
  return n;
}

class DirectorySource : public FrameSource {
 public:
  DirectorySource(std::vector<std::string> files, double fps, Pacing pacing)
      : files_(std::move(files)),
        fps_(fps),
        pacing_(pacing),
        start_(MonotonicNow()) {}

  absl::StatusOr<CapturedFrame> Next() override {
    if (pacing_ == Pacing::kRealTime) {
      // Behind (the link or server slower than the camera): on to the frame
      // due now.
      const auto due_now = static_cast<size_t>(
          std::max(0.0, absl::ToDoubleSeconds(MonotonicNow() - start_) * fps_));
      if (due_now > next_) {
        const size_t to = std::min(due_now, files_.size());
        skipped_ += static_cast<int64_t>(to - next_);
        next_ = to;
      }
    }
    if (next_ >= files_.size()) {
      return absl::OutOfRangeError("end of the image folder");
    }
    const size_t i = next_++;
    CapturedFrame f;
    f.index = static_cast<int64_t>(i);
    f.time = start_ + absl::Seconds(static_cast<double>(i) / fps_);
    // Played in real time, as the camera would have delivered them.
    if (pacing_ == Pacing::kRealTime) absl::SleepFor(f.time - MonotonicNow());
    f.bgr = cv::imread(files_[i], cv::IMREAD_COLOR);
    if (f.bgr.empty()) {
      return absl::DataLossError(
          absl::StrCat("cannot decode ", files_[i], " as an image"));
    }
    return f;
  }

  int64_t skipped() const override { return skipped_; }
  std::optional<int64_t> frame_count() const override {
    return static_cast<int64_t>(files_.size());
  }

 private:
  std::vector<std::string> files_;
  double fps_;
  Pacing pacing_;
  absl::Time start_;
  size_t next_ = 0;
  int64_t skipped_ = 0;
};

class CaptureSource : public FrameSource {
 public:
  // `pacing` applies to a file only.
  CaptureSource(std::unique_ptr<cv::VideoCapture> capture, std::string name,
                bool file, Pacing pacing)
      : capture_(std::move(capture)),
        name_(std::move(name)),
        file_(file),
        real_time_(file && pacing == Pacing::kRealTime),
        start_(MonotonicNow()) {}

  absl::StatusOr<CapturedFrame> Next() override {
    CapturedFrame f;
    if (real_time_) {
      // Behind: on to the frame due now, decoding nothing. The position is
      // the time of the frame last read (0 before the first), so the next
      // one is a frame later, and it is stale once the one after it is due.
      const double now_ms = absl::ToDoubleMilliseconds(MonotonicNow() - start_);
      auto next_ms = [this] {
        return next_index_ == 0
                   ? 0.0
                   : capture_->get(cv::CAP_PROP_POS_MSEC) + frame_ms_;
      };
      while (next_ms() + frame_ms_ <= now_ms && capture_->grab()) {
        ++skipped_;
        ++next_index_;
      }
    }
    if (!capture_->read(f.bgr) || f.bgr.empty()) {
      if (file_) return absl::OutOfRangeError("end of " + name_);
      return absl::UnavailableError(name_ + " delivered no frame");
    }
    f.index = next_index_++;
    // A file's frames keep their own spacing (and play in real time when
    // asked to); a camera's are stamped now.
    if (file_) {
      f.time =
          start_ + absl::Milliseconds(capture_->get(cv::CAP_PROP_POS_MSEC));
      if (real_time_) absl::SleepFor(f.time - MonotonicNow());
    } else {
      f.time = MonotonicNow();
    }
    return f;
  }

  int64_t skipped() const override { return skipped_; }
  std::optional<int64_t> frame_count() const override {
    // A container without a frame count in its header reports 0 (or less).
    const double count = capture_->get(cv::CAP_PROP_FRAME_COUNT);
    if (!file_ || !(count >= 1)) return std::nullopt;
    return static_cast<int64_t>(count);
  }

 private:
  std::unique_ptr<cv::VideoCapture> capture_;
  std::string name_;
  bool file_;
  bool real_time_;
  absl::Time start_;
  // One frame's spacing in the file (25 fps when it does not say).
  double frame_ms_ = 1000.0 / (capture_->get(cv::CAP_PROP_FPS) > 0
                                   ? capture_->get(cv::CAP_PROP_FPS)
                                   : 25.0);
  int64_t skipped_ = 0;
  int64_t next_index_ = 0;
};

}  // namespace

absl::StatusOr<std::vector<std::string>> ListImages(const std::string& dir) {
  std::error_code ec;
  fs::directory_iterator it(dir, ec);
  if (ec) {
    return absl::NotFoundError(
        absl::StrCat("cannot list ", dir, ": ", ec.message()));
  }
  struct Entry {
    std::optional<unsigned long long> number;
    std::string name, path;
  };
  std::vector<Entry> entries;
  for (const fs::directory_entry& e : it) {
    if (!e.is_regular_file()) continue;
    const std::string ext =
        absl::AsciiStrToLower(e.path().extension().string());
    static const char* kImages[] = {".jpg", ".jpeg", ".png", ".bmp",
                                    ".tif", ".tiff", ".ppm", ".pgm"};
    if (std::none_of(std::begin(kImages), std::end(kImages),
                     [&ext](const char* x) { return ext == x; })) {
      continue;
    }
    entries.push_back({NumberIn(e.path().stem().string()),
                       e.path().filename().string(), e.path().string()});
  }
  if (entries.empty()) {
    return absl::NotFoundError(absl::StrCat("no images in ", dir));
  }
  // Numbered names in number order, unnumbered ones after them.
  std::sort(entries.begin(), entries.end(), [](const Entry& a, const Entry& b) {
    if (a.number.has_value() != b.number.has_value()) {
      return a.number.has_value();
    }
    if (a.number != b.number) return *a.number < *b.number;
    return a.name < b.name;
  });
  std::vector<std::string> out;
  out.reserve(entries.size());
  for (Entry& e : entries) out.push_back(std::move(e.path));
  return out;
}

absl::StatusOr<std::unique_ptr<FrameSource>> OpenFrameSource(
    const std::string& source, double fps, Pacing pacing) {
  if (absl::StartsWith(source, "dir:")) {
    auto files = ListImages(source.substr(4));
    if (!files.ok()) return files.status();
    return std::make_unique<DirectorySource>(std::move(*files), fps, pacing);
  }
  auto capture = std::make_unique<cv::VideoCapture>();
  if (absl::StartsWith(source, "device:")) {
    int index;
    if (!absl::SimpleAtoi(source.substr(7), &index) || index < 0) {
      return absl::InvalidArgumentError(absl::StrCat(
          "camera source \"", source, "\": expected device:N with N >= 0"));
    }
    if (!capture->open(index, cv::CAP_V4L2)) {
      return absl::NotFoundError(
          absl::StrCat("cannot open camera /dev/video", index));
    }
    return std::make_unique<CaptureSource>(
        std::move(capture), absl::StrCat("/dev/video", index), false, pacing);
  }
  if (absl::StartsWith(source, "file:")) {
    const std::string path = source.substr(5);
    if (!fs::is_regular_file(path) || !capture->open(path)) {
      return absl::NotFoundError(absl::StrCat("cannot open video ", path));
    }
    return std::make_unique<CaptureSource>(std::move(capture), path, true,
                                           pacing);
  }
  return absl::InvalidArgumentError(
      absl::StrCat("camera source \"", source,
                   "\": expected device:N, file:PATH or dir:PATH"));
}

}  // namespace diverlink::client
