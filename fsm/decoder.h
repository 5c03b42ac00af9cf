// SPDX-License-Identifier: Apache-2.0
//
// The instruction decoder: turns one gesture observation per frame into
// accepted instruction tokens and, when the grammar's end token is accepted,
// a structured instruction. It enforces the robustness rules of
// ../shared/spec/gestures.md:
//   - a token is accepted only after `hold_frames` consecutive frames;
//   - a held token with no transition from the current state is ignored
//     (reported once): it neither advances nor resets the instruction, and
//     is accepted if the state gives it one while it is still held (the
//     partial instruction abandoned under it);
//   - one continuous hold accepts a token once; showing it again needs a
//     release (another observation or no hands) in between;
//   - a partial instruction with no accepted token for `abandon_timeout`
//     (measured in frame capture time) is abandoned and reported;
//   - only the end token emits an instruction.
//
// A Decoder is not thread-safe: one session owns it and feeds it frames in
// order. Observe() does not allocate except when a token is accepted.

#ifndef DIVERLINK_FSM_DECODER_H_
#define DIVERLINK_FSM_DECODER_H_

#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/time/time.h"
#include "fsm/grammar.h"

namespace diverlink::fsm {

struct DecoderOptions {
  // Consecutive frames a token must be seen before it is accepted (>= 1).
  int hold_frames = 10;
  // A partial instruction with no accepted token for this long is dropped.
  absl::Duration abandon_timeout = absl::Seconds(30);
};

struct Clause {
  std::string task;  // Task token name; empty for an argument-only clause.
  int program = Grammar::kNone;
  int parameter = Grammar::kNone;
  std::string action;
  std::optional<absl::Duration> duration;
};

struct Instruction {
  uint64_t id = 0;   // Per decoder, from 1.
  std::string kind;  // Name of the BEGIN_INSTRUCTION token, e.g. "STOP".
  std::vector<Clause> clauses;
  std::vector<int> tokens;  // Grammar token indices, in order.
  std::string end_token;    // Name of the token that only emitted, e.g. "GO".
  absl::Time complete_time;

  // Text form, e.g. "STOP HOVER 50s GO" or "CONTD PARAM 3 DECREASE GO".
  std::string Text() const;
};

enum class EventKind : uint8_t {
  kTokenAccepted,
  kTokenIgnored,
  kInstructionEmitted,
  kInstructionAbandoned,
};

struct Event {
  EventKind kind;
  int token;  // Grammar token index, or Grammar::kNone.
};

// What one Observe() did.
struct Step {
  std::array<Event, 3> events;
  int event_count = 0;
  // The instruction completed by this frame; valid until the next call.
  const Instruction* emitted = nullptr;
  // The text of what was abandoned, when an event is kInstructionAbandoned.
  std::string abandoned_text;
};

class Decoder {
 public:
  // `grammar` must not be null.
  Decoder(std::shared_ptr<const Grammar> grammar, DecoderOptions options);

  Decoder(const Decoder&) = delete;
  Decoder& operator=(const Decoder&) = delete;

  // Feeds the observation of one frame: a gesture pair, or nullopt when no
  // token was seen (no hands, one hand). `capture_time` must not go back.
  Step Observe(std::optional<GesturePair> observation, absl::Time capture_time);

  // Drops the partial instruction, if any, and returns its text (empty when
  // there was none). The hold in progress restarts.
  std::string Reset();

  // Takes effect from the next frame; hold_frames below 1 is taken as 1.
  void set_options(const DecoderOptions& options);
  const DecoderOptions& options() const { return options_; }

  const Grammar& grammar() const { return *grammar_; }
  const std::shared_ptr<const Grammar>& shared_grammar() const {
    return grammar_;
  }

  int state() const { return state_; }
  // Accepted tokens of the partial instruction.
  const std::vector<int>& accepted_tokens() const { return partial_.tokens; }
  // The token seen in the current run of frames, or Grammar::kNone.
  int held_token() const { return held_token_; }
  // How long it has been held, capped at hold_frames.
  int held_frames() const;
  // Whether the held token has a transition from the current state.
  bool held_token_valid() const;
  // Text of the partial instruction, e.g. "STOP HOVER".
  std::string PartialText() const { return partial_.Text(); }
  uint64_t instructions_emitted() const { return next_id_ - 1; }

 private:
  void Accept(int token, const Grammar::Transition& t, absl::Time now,
              Step& step);
  void ClearPartial();
  Clause& CurrentClause();

  std::shared_ptr<const Grammar> grammar_;
  DecoderOptions options_;
  int state_;
  int held_token_ = Grammar::kNone;
  int held_count_ = 0;
  // What became of the current run of frames once it was held long enough.
  enum class HeldOutcome { kPending, kAccepted, kIgnored };
  HeldOutcome held_outcome_ = HeldOutcome::kPending;
  absl::Time last_progress_ = absl::InfinitePast();
  Instruction partial_;
  Instruction emitted_;
  uint64_t next_id_ = 1;
};

}  // namespace diverlink::fsm

#endif  // DIVERLINK_FSM_DECODER_H_
