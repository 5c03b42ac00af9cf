// SPDX-License-Identifier: Apache-2.0
//
// An instruction grammar: which {left, right} hand-gesture pairs show which
// instruction tokens, and the finite-state machine that turns accepted
// tokens into instructions. Grammars are user-editable protobuf text files
// (schema: fsm/grammar.proto; the shipped ones are in config/grammar/).
//
// A Grammar is immutable once parsed and safe to share between threads and
// sessions without synchronization.

#ifndef DIVERLINK_FSM_GRAMMAR_H_
#define DIVERLINK_FSM_GRAMMAR_H_

#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace diverlink::fsm {

// The ten hand gestures; the value is the model class id (gestures.md).
enum class Gesture : uint8_t {
  kZero = 0,
  kOne,
  kTwo,
  kThree,
  kFour,
  kFive,
  kLeft,
  kRight,
  kPic,
  kOk,
};
inline constexpr int kGestureCount = 10;

// gestures.md's names: "zero" ... "five", "left", "right", "pic", "ok".
const char* GestureName(Gesture gesture);
std::optional<Gesture> GestureFromName(absl::string_view name);

// A gesture token: the diver's own left and right hand.
struct GesturePair {
  Gesture left;
  Gesture right;
};

// Bit flags of what a transition does (mirrors diverlink.grammar.Effect).
enum Effect : uint8_t {
  kBeginInstruction = 1 << 0,
  kBeginClause = 1 << 1,
  kSetDuration = 1 << 2,
  kSetProgram = 1 << 3,
  kSetParameter = 1 << 4,
  kSetAction = 1 << 5,
  kEmit = 1 << 6,
};

class Grammar {
 public:
  static constexpr int kNone = -1;

  struct Token {
    std::string name;
    int name_id;  // Index into token_names(); tokens sharing a name share it.
    int value;    // The digit it carries, or kNone.
    GesturePair pair;
  };

  struct Transition {
    int to;           // Next state.
    uint8_t effects;  // Effect bits.
  };

  // Parses and checks a grammar. `source` names the text in errors, which
  // read "source:line:column: message" (1-based) and are INVALID_ARGUMENT.
  static absl::StatusOr<std::shared_ptr<const Grammar>> Parse(
      absl::string_view text, absl::string_view source);

  // Reads and parses a grammar file. NOT_FOUND when it cannot be read.
  static absl::StatusOr<std::shared_ptr<const Grammar>> LoadFile(
      const std::string& path);

  Grammar(const Grammar&) = delete;
  Grammar& operator=(const Grammar&) = delete;

  const std::string& name() const { return name_; }
  const std::string& description() const { return description_; }
  // Seconds per unit of a duration's value; a grammar file may set 1 to
  // kMaxDurationUnitSeconds (0 there means 10).
  static constexpr int kMaxDurationUnitSeconds = 3600;
  int duration_unit_seconds() const { return duration_unit_seconds_; }

  // The token a gesture pair shows, or kNone.
  int TokenFor(GesturePair pair) const {
    return pair_to_token_[static_cast<int>(pair.left) * kGestureCount +
                          static_cast<int>(pair.right)];
  }
  const Token& token(int index) const { return tokens_[index]; }
  int token_count() const { return static_cast<int>(tokens_.size()); }

  int start_state() const { return start_state_; }
  const std::string& state_name(int state) const { return state_names_[state]; }
  int state_count() const { return static_cast<int>(state_names_.size()); }

  // The transition a token fires from a state, or nullptr when it has none.
  const Transition* Find(int state, int token) const {
    const int16_t t =
        transition_table_[state * name_count_ + tokens_[token].name_id];
    return t < 0 ? nullptr : &transitions_[t];
  }

 private:
  Grammar() = default;
  friend class GrammarBuilder;

  std::string name_;
  std::string description_;
  int duration_unit_seconds_ = 10;
  std::array<int16_t, kGestureCount * kGestureCount> pair_to_token_{};
  std::vector<Token> tokens_;
  int name_count_ = 0;
  int start_state_ = 0;
  std::vector<std::string> state_names_;
  std::vector<Transition> transitions_;
  std::vector<int16_t> transition_table_;  // [state * name_count_ + name_id]
};

}  // namespace diverlink::fsm

#endif  // DIVERLINK_FSM_GRAMMAR_H_
