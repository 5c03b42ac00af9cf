// SPDX-License-Identifier: Apache-2.0
//
// diverlink-batch's progress on standard error. On a terminal, one bar
// redrawn in place:
//
//   dive.mp4 [#########...........]  45%  36/80 frames  24.1 fps  ETA 2 s
//
// elsewhere (a log, CI) a plain line at each 10 % step, so a log stays
// short. A recording whose length is not known shows the count and rate
// only (on a terminal redrawn, elsewhere a line every 100 frames).
//
// Time is passed in, so the text depends on nothing but the arguments. Not
// thread-safe.

#ifndef DIVERLINK_CLIENT_BATCH_PROGRESS_H_
#define DIVERLINK_CLIENT_BATCH_PROGRESS_H_

#include <cstdint>
#include <optional>
#include <string>

#include "absl/time/time.h"

namespace diverlink::batch {

class Progress {
 public:
  // `name` labels the line; `total` is the recording's frame count when
  // known; `tty`: redraw one line in place. The rate counts from `start`.
  Progress(std::string name, std::optional<int64_t> total, bool tty,
           absl::Time start);

  // What to write now that `done` frames are answered at `now`; empty when
  // nothing is due (a terminal is redrawn at most ten times a second, and
  // always at the last frame; nothing twice).
  std::string Update(int64_t done, absl::Time now);
  // What to write when the recording ends after `done` frames: the last
  // state unless it was just written, and on a terminal the end of the
  // line.
  std::string Finish(int64_t done, absl::Time now);

 private:
  // The state without a bar: "36/80 frames  24.1 fps  ETA 2 s".
  std::string Figures(int64_t done, absl::Time now) const;
  std::string Draw(int64_t done, absl::Time now);

  std::string name_;
  std::optional<int64_t> total_;
  bool tty_;
  absl::Time start_;
  absl::Time last_draw_ = absl::InfinitePast();
  int64_t last_done_ = -1;  // What the last text written showed.
  int64_t last_step_ = 0;   // Of 10 % (or 100 frames), the last one shown.
};

}  // namespace diverlink::batch

#endif  // DIVERLINK_CLIENT_BATCH_PROGRESS_H_
