// SPDX-License-Identifier: Apache-2.0

#include "client/batch/progress.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace diverlink::batch {
namespace {

constexpr int kBarWidth = 20;
// A recording of unknown length logs a line per this many frames.
constexpr int64_t kUnknownStep = 100;

}  // namespace

Progress::Progress(std::string name, std::optional<int64_t> total, bool tty,
                   absl::Time start)
    : name_(std::move(name)),
      total_(total.has_value() && *total > 0 ? total : std::nullopt),
      tty_(tty),
      start_(start) {}

std::string Progress::Figures(int64_t done, absl::Time now) const {
  const double elapsed_s = absl::ToDoubleSeconds(now - start_);
  const double fps = elapsed_s > 0 ? static_cast<double>(done) / elapsed_s : 0;
  const std::string rate =
      fps > 0 ? absl::StrFormat("%.1f fps", fps) : std::string("-- fps");
  if (!total_.has_value()) return absl::StrCat(done, " frames  ", rate);
  std::string eta = "--";
  if (fps > 0) {
    const double left_s =
        static_cast<double>(std::max<int64_t>(*total_ - done, 0)) / fps;
    eta = left_s < 120 ? absl::StrFormat("%.0f s", std::ceil(left_s))
                       : absl::StrFormat("%.0f min", std::ceil(left_s / 60));
  }
  return absl::StrCat(done, "/", *total_, " frames  ", rate, "  ETA ", eta);
}

std::string Progress::Draw(int64_t done, absl::Time now) {
  last_done_ = done;
  last_draw_ = now;
  if (!total_.has_value()) {
    return tty_ ? absl::StrCat("\r", name_, "  ", Figures(done, now), "\x1b[K")
                : absl::StrCat(name_, ": ", Figures(done, now), "\n");
  }
  // A header that undercounts the frames must not run the bar past its end.
  const int64_t shown = std::min(done, *total_);
  const int percent = static_cast<int>(100 * shown / *total_);
  if (!tty_) {
    return absl::StrFormat("%s: %d%%  %s\n", name_, percent,
                           Figures(done, now));
  }
  const int filled = static_cast<int>(kBarWidth * shown / *total_);
  return absl::StrFormat(
      "\r%s [%s%s] %3d%%  %s\x1b[K", name_, std::string(filled, '#'),
      std::string(kBarWidth - filled, '.'), percent, Figures(done, now));
}

std::string Progress::Update(int64_t done, absl::Time now) {
  if (done == last_done_) return "";
  const bool last = total_.has_value() && done >= *total_;
  if (tty_) {
    if (!last && now - last_draw_ < absl::Milliseconds(100)) return "";
    return Draw(done, now);
  }
  // Steps of 10 % (or of 100 frames); one line for however many a frame
  // crossed.
  const int64_t step = total_.has_value()
                           ? 10 * std::min(done, *total_) / *total_
                           : done / kUnknownStep;
  if (step <= last_step_) return "";
  last_step_ = step;
  return Draw(done, now);
}

std::string Progress::Finish(int64_t done, absl::Time now) {
  std::string text = done == last_done_ ? "" : Draw(done, now);
  if (tty_) text += "\n";
  return text;
}

}  // namespace diverlink::batch
