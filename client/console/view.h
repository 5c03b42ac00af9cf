// SPDX-License-Identifier: Apache-2.0
//
// What the operator's console shows of one watched session, free of any
// terminal: a SessionView folds the watch stream (the session, then each
// result) into the state worth showing, and renders it either as a screen
// of at most `height` lines of at most `width` columns (the live view) or
// as one line per result (when the output is not a terminal).
//
// Not thread-safe.

#ifndef DIVERLINK_CLIENT_CONSOLE_VIEW_H_
#define DIVERLINK_CLIENT_CONSOLE_VIEW_H_

#include <deque>
#include <string>
#include <vector>

#include "absl/time/time.h"
#include "diverlink/v1/diverlink.pb.h"

namespace diverlink::console {

class SessionView {
 public:
  // The first message of a watch: the session as it was.
  void OnSession(const v1::Session& session);
  // Each later message; `dropped` results were lost before it.
  void OnResult(const v1::FrameResult& result, uint32_t dropped);

  // The live screen: header, diver, hands, decoder with a bar for the token
  // being held, the last instructions, drops and the last error. Every line
  // fits `width`; at most `height` lines (the oldest instructions go first).
  std::vector<std::string> Screen(int width, int height) const;

  // One line for the latest result, for a pipe or a log.
  std::string Line() const;

  int results() const { return results_; }
  // The newest instruction's text; empty before the first.
  std::string last_instruction() const {
    return instructions_.empty() ? std::string() : instructions_.back().text;
  }
  uint64_t dropped() const { return dropped_; }

 private:
  struct Said {
    absl::Time time;
    std::string text;
  };

  v1::Session session_;
  v1::FrameResult last_;
  int results_ = 0;
  uint64_t dropped_ = 0;
  uint64_t rejected_ = 0;
  std::string last_error_;
  std::deque<Said> instructions_;  // Newest last.
};

// "{five,ok}"-style names: the gesture's name, "-" for a hand not seen.
std::string GestureName(v1::Gesture gesture);

// "NUM 5"-style text of a token; just its name when it carries no digit.
std::string TokenText(const v1::InstructionToken& token);

// A bar of `width` cells, `done` of `total` filled: "[####....] 2/4".
std::string ProgressBar(uint32_t done, uint32_t total, int width);

}  // namespace diverlink::console

#endif  // DIVERLINK_CLIENT_CONSOLE_VIEW_H_
