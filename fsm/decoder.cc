// SPDX-License-Identifier: Apache-2.0

#include "fsm/decoder.h"

#include <algorithm>
#include <utility>

#include "absl/strings/str_cat.h"

namespace diverlink::fsm {
namespace {

void AppendClause(const Clause& clause, std::string& out) {
  auto word = [&out](absl::string_view w) {
    if (w.empty()) return;
    if (!out.empty()) out += ' ';
    out.append(w.data(), w.size());
  };
  word(clause.task);
  if (clause.program != Grammar::kNone) word(absl::StrCat(clause.program));
  if (clause.parameter != Grammar::kNone) word(absl::StrCat(clause.parameter));
  word(clause.action);
  if (clause.duration) {
    word(absl::StrCat(absl::ToInt64Seconds(*clause.duration), "s"));
  }
}

}  // namespace

std::string Instruction::Text() const {
  std::string out = kind;
  for (size_t i = 0; i < clauses.size(); ++i) {
    if (i > 0) out += " AND";
    AppendClause(clauses[i], out);
  }
  if (!end_token.empty()) {
    if (!out.empty()) out += ' ';
    out += end_token;
  }
  return out;
}

Decoder::Decoder(std::shared_ptr<const Grammar> grammar, DecoderOptions options)
    : grammar_(std::move(grammar)), state_(grammar_->start_state()) {
  set_options(options);
}

void Decoder::set_options(const DecoderOptions& options) {
  options_ = options;
  options_.hold_frames = std::max(1, options_.hold_frames);
}

int Decoder::held_frames() const {
  return std::min(held_count_, options_.hold_frames);
}

bool Decoder::held_token_valid() const {
  return held_token_ != Grammar::kNone &&
         grammar_->Find(state_, held_token_) != nullptr;
}

Step Decoder::Observe(std::optional<GesturePair> observation,
                      absl::Time capture_time) {
  Step step;
  if (state_ != grammar_->start_state() &&
      capture_time - last_progress_ > options_.abandon_timeout) {
    step.abandoned_text = partial_.Text();
    step.events[step.event_count++] = {EventKind::kInstructionAbandoned,
                                       Grammar::kNone};
    ClearPartial();
  }

  const int token =
      observation ? grammar_->TokenFor(*observation) : Grammar::kNone;
  if (token != held_token_) {
    held_token_ = token;
    held_count_ = 0;
    held_outcome_ = HeldOutcome::kPending;
  }
  if (token == Grammar::kNone) return step;
  if (held_count_ < options_.hold_frames) ++held_count_;
  if (held_outcome_ == HeldOutcome::kAccepted ||
      held_count_ < options_.hold_frames) {
    return step;
  }

  // An ignored token is looked up again on every frame it stays held: the
  // state can change under it (an abandoned instruction), and a diver who
  // signs STOP as a stray partial instruction times out means that STOP.
  if (const Grammar::Transition* t = grammar_->Find(state_, token)) {
    held_outcome_ = HeldOutcome::kAccepted;
    Accept(token, *t, capture_time, step);
  } else if (held_outcome_ == HeldOutcome::kPending) {
    held_outcome_ = HeldOutcome::kIgnored;
    step.events[step.event_count++] = {EventKind::kTokenIgnored, token};
  }
  return step;
}

void Decoder::Accept(int token, const Grammar::Transition& t, absl::Time now,
                     Step& step) {
  const Grammar::Token& tok = grammar_->token(token);
  step.events[step.event_count++] = {EventKind::kTokenAccepted, token};
  partial_.tokens.push_back(token);
  last_progress_ = now;

  if (t.effects & kBeginInstruction) partial_.kind = tok.name;
  if (t.effects & kBeginClause) {
    partial_.clauses.emplace_back();
    partial_.clauses.back().task = tok.name;
  }
  if (t.effects & kSetDuration) {
    CurrentClause().duration =
        absl::Seconds(int64_t{tok.value} * grammar_->duration_unit_seconds());
  }
  if (t.effects & kSetProgram) CurrentClause().program = tok.value;
  if (t.effects & kSetParameter) CurrentClause().parameter = tok.value;
  if (t.effects & kSetAction) CurrentClause().action = tok.name;
  state_ = t.to;

  if (t.effects & kEmit) {
    // A token whose only job is to end the instruction shows in its text.
    if (t.effects == kEmit) partial_.end_token = tok.name;
    partial_.id = next_id_++;
    partial_.complete_time = now;
    emitted_ = std::move(partial_);
    ClearPartial();
    step.events[step.event_count++] = {EventKind::kInstructionEmitted, token};
    step.emitted = &emitted_;
  }
}

Clause& Decoder::CurrentClause() {
  if (partial_.clauses.empty()) partial_.clauses.emplace_back();
  return partial_.clauses.back();
}

void Decoder::ClearPartial() {
  partial_ = Instruction();
  state_ = grammar_->start_state();
}

std::string Decoder::Reset() {
  std::string text =
      state_ == grammar_->start_state() ? std::string() : partial_.Text();
  ClearPartial();
  held_token_ = Grammar::kNone;
  held_count_ = 0;
  held_outcome_ = HeldOutcome::kPending;
  return text;
}

}  // namespace diverlink::fsm
