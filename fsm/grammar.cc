// SPDX-License-Identifier: Apache-2.0

#include "fsm/grammar.h"

#include <limits>
#include <utility>

#include "absl/container/flat_hash_map.h"
#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "common/textproto.h"
#include "fsm/grammar.pb.h"
#include "google/protobuf/text_format.h"

namespace diverlink::fsm {
namespace {

constexpr const char* kGestureNames[kGestureCount] = {
    "zero", "one",  "two",   "three", "four",
    "five", "left", "right", "pic",   "ok"};

}  // namespace

const char* GestureName(Gesture gesture) {
  return kGestureNames[static_cast<int>(gesture)];
}

std::optional<Gesture> GestureFromName(absl::string_view name) {
  for (int i = 0; i < kGestureCount; ++i) {
    if (name == kGestureNames[i]) return static_cast<Gesture>(i);
  }
  return std::nullopt;
}
namespace {

using google::protobuf::Descriptor;
using google::protobuf::FieldDescriptor;
using google::protobuf::TextFormat;
using GrammarProto = ::diverlink::grammar::Grammar;
using ::diverlink::grammar::HandGesture_Name;
using ::diverlink::grammar::TokenDef;
using StateProto = ::diverlink::grammar::State;
using TransitionProto = ::diverlink::grammar::Transition;
using EffectProto = ::diverlink::grammar::Effect;

uint8_t EffectBit(EffectProto effect);

}  // namespace

// Turns a parsed GrammarProto into a Grammar, reporting semantic errors at
// the position of the offending field.
class GrammarBuilder {
 public:
  GrammarBuilder(const GrammarProto& proto,
                 const TextFormat::ParseInfoTree& locations,
                 absl::string_view source)
      : proto_(proto), locations_(locations), source_(source) {}

  absl::StatusOr<std::shared_ptr<const Grammar>> Build() {
    auto grammar = std::shared_ptr<Grammar>(new Grammar());
    grammar->name_ = proto_.name();
    grammar->description_ = proto_.description();
    if (proto_.name().empty())
      return Error(Field(proto_, "name"), -1, "grammar needs a name");
    // A larger unit would overflow the clause's seconds (value up to 999).
    if (proto_.duration_unit_seconds() >
        static_cast<uint32_t>(Grammar::kMaxDurationUnitSeconds)) {
      return Error(Field(proto_, "duration_unit_seconds"), -1,
                   absl::StrCat("duration_unit_seconds must be at most ",
                                Grammar::kMaxDurationUnitSeconds, " seconds"));
    }
    grammar->duration_unit_seconds_ =
        proto_.duration_unit_seconds() == 0
            ? 10
            : static_cast<int>(proto_.duration_unit_seconds());
    if (absl::Status s = BuildTokens(*grammar); !s.ok()) return s;
    if (absl::Status s = BuildStates(*grammar); !s.ok()) return s;
    return std::shared_ptr<const Grammar>(std::move(grammar));
  }

 private:
  static const FieldDescriptor* Field(const google::protobuf::Message& m,
                                      const char* name) {
    return m.GetDescriptor()->FindFieldByName(name);
  }

  // An error at `field`[index] of the message whose location tree is `tree`
  // (the root when null); falls back to the enclosing position.
  absl::Status ErrorIn(const TextFormat::ParseInfoTree* tree,
                       const FieldDescriptor* field, int index,
                       absl::string_view message,
                       TextFormat::ParseLocation fallback = {}) const {
    if (tree == nullptr) tree = &locations_;
    TextFormat::ParseLocation at = fallback;
    if (!field->is_repeated() || index >= 0) {
      const TextFormat::ParseLocation own = tree->GetLocation(field, index);
      if (own.line >= 0) at = own;
    }
    if (at.line < 0) {
      return absl::InvalidArgumentError(absl::StrCat(source_, ": ", message));
    }
    return absl::InvalidArgumentError(absl::StrCat(
        source_, ":", at.line + 1, ":", at.column + 1, ": ", message));
  }
  absl::Status Error(const FieldDescriptor* field, int index,
                     absl::string_view message) const {
    return ErrorIn(nullptr, field, index, message);
  }

  absl::Status BuildTokens(Grammar& g) {
    g.pair_to_token_.fill(Grammar::kNone);
    const FieldDescriptor* token_field = Field(proto_, "token");
    absl::flat_hash_map<std::string, bool> name_has_value;
    for (int i = 0; i < proto_.token_size(); ++i) {
      const TokenDef& def = proto_.token(i);
      const TextFormat::ParseInfoTree* tree =
          locations_.GetTreeForNested(token_field, i);
      const TextFormat::ParseLocation here =
          locations_.GetLocation(token_field, i);
      if (def.name().empty()) {
        return ErrorIn(tree, Field(def, "name"), -1, "token needs a name",
                       here);
      }
      const bool has_value = def.has_value();
      auto [it, inserted] = name_has_value.try_emplace(def.name(), has_value);
      if (!inserted && it->second != has_value) {
        return ErrorIn(tree, Field(def, "value"), -1,
                       absl::StrCat("token \"", def.name(),
                                    "\": either every pair of a name carries a "
                                    "value or none does"),
                       here);
      }
      if (has_value && (def.value() < 0 || def.value() > 999)) {
        return ErrorIn(tree, Field(def, "value"), -1,
                       "token value must be between 0 and 999", here);
      }
      // Text format takes a number for an enum, and proto3 keeps numbers
      // it has no name for.
      for (const auto& [field, gesture] :
           {std::pair{"left", def.left()}, std::pair{"right", def.right()}}) {
        if (!HandGesture_IsValid(gesture)) {
          return ErrorIn(tree, Field(def, field), -1,
                         absl::StrCat("token \"", def.name(), "\": ", field,
                                      " gesture ", gesture,
                                      " is not one of ZERO-FIVE, LEFT, "
                                      "RIGHT, PIC, OK"),
                         here);
        }
      }
      const int slot = def.left() * kGestureCount + def.right();
      if (g.pair_to_token_[slot] != Grammar::kNone) {
        const Grammar::Token& other = g.tokens_[g.pair_to_token_[slot]];
        return ErrorIn(
            tree, Field(def, "left"), -1,
            absl::StrCat("gesture pair {", HandGesture_Name(def.left()), ", ",
                         HandGesture_Name(def.right()),
                         "} already shows token \"", other.name, "\""),
            here);
      }
      auto [name_it, new_name] =
          name_ids_.try_emplace(def.name(), static_cast<int>(name_ids_.size()));
      if (!new_name) {
        for (const Grammar::Token& other : g.tokens_) {
          if (other.name == def.name() && other.value == def.value()) {
            return ErrorIn(
                tree, Field(def, "value"), -1,
                absl::StrCat("token \"", def.name(),
                             "\" is defined twice with the same value"),
                here);
          }
        }
      }
      g.pair_to_token_[slot] = static_cast<int16_t>(g.tokens_.size());
      g.tokens_.push_back(Grammar::Token{
          def.name(), name_it->second,
          has_value ? static_cast<int>(def.value()) : Grammar::kNone,
          GesturePair{static_cast<Gesture>(def.left()),
                      static_cast<Gesture>(def.right())}});
      valued_names_[def.name()] = has_value;
    }
    if (g.tokens_.empty())
      return Error(token_field, -1, "grammar defines no token");
    g.name_count_ = static_cast<int>(name_ids_.size());
    return absl::OkStatus();
  }

  absl::Status BuildStates(Grammar& g) {
    const FieldDescriptor* state_field = Field(proto_, "state");
    absl::flat_hash_map<std::string, int> state_ids;
    for (int i = 0; i < proto_.state_size(); ++i) {
      const StateProto& s = proto_.state(i);
      const TextFormat::ParseInfoTree* tree =
          locations_.GetTreeForNested(state_field, i);
      const TextFormat::ParseLocation here =
          locations_.GetLocation(state_field, i);
      if (s.name().empty()) {
        return ErrorIn(tree, Field(s, "name"), -1, "state needs a name", here);
      }
      if (!state_ids.try_emplace(s.name(), i).second) {
        return ErrorIn(
            tree, Field(s, "name"), -1,
            absl::StrCat("state \"", s.name(), "\" is defined twice"), here);
      }
      g.state_names_.push_back(s.name());
    }
    if (g.state_names_.empty())
      return Error(state_field, -1, "grammar defines no state");
    auto start = state_ids.find(proto_.start());
    if (start == state_ids.end()) {
      return Error(
          Field(proto_, "start"), -1,
          absl::StrCat("start state \"", proto_.start(), "\" is not defined"));
    }
    g.start_state_ = start->second;

    g.transition_table_.assign(g.state_names_.size() * g.name_count_, -1);
    for (int i = 0; i < proto_.state_size(); ++i) {
      const StateProto& s = proto_.state(i);
      const TextFormat::ParseInfoTree* state_tree =
          locations_.GetTreeForNested(state_field, i);
      const FieldDescriptor* on_field = Field(s, "on");
      for (int j = 0; j < s.on_size(); ++j) {
        const TransitionProto& t = s.on(j);
        const TextFormat::ParseInfoTree* tree =
            state_tree->GetTreeForNested(on_field, j);
        const TextFormat::ParseLocation here =
            state_tree->GetLocation(on_field, j);
        auto name = name_ids_.find(t.token());
        if (name == name_ids_.end()) {
          return ErrorIn(tree, Field(t, "token"), -1,
                         absl::StrCat("state \"", s.name(),
                                      "\": unknown token \"", t.token(), "\""),
                         here);
        }
        uint8_t effects = 0;
        for (int e = 0; e < t.effects_size(); ++e) {
          const uint8_t bit = EffectBit(t.effects(e));
          if (bit == 0) {
            return ErrorIn(tree, Field(t, "effects"), e,
                           "EFFECT_UNSPECIFIED is not an effect", here);
          }
          effects |= bit;
        }
        const uint8_t needs_value = kSetDuration | kSetProgram | kSetParameter;
        if ((effects & needs_value) && !valued_names_[t.token()]) {
          return ErrorIn(tree, Field(t, "effects"), 0,
                         absl::StrCat("token \"", t.token(),
                                      "\" carries no value for SET_DURATION, "
                                      "SET_PROGRAM or SET_PARAMETER"),
                         here);
        }
        int to;
        if (effects & kEmit) {
          if (!t.to().empty() && t.to() != proto_.start()) {
            return ErrorIn(
                tree, Field(t, "to"), -1,
                "a transition that EMITs returns to the start state; "
                "leave `to` empty",
                here);
          }
          to = g.start_state_;
        } else {
          auto next = state_ids.find(t.to());
          if (next == state_ids.end()) {
            return ErrorIn(
                tree, Field(t, "to"), -1,
                absl::StrCat("state \"", s.name(), "\": unknown next state \"",
                             t.to(), "\""),
                here);
          }
          to = next->second;
        }
        int16_t& slot = g.transition_table_[i * g.name_count_ + name->second];
        if (slot >= 0) {
          return ErrorIn(
              tree, Field(t, "token"), -1,
              absl::StrCat("state \"", s.name(), "\" has two transitions on \"",
                           t.token(), "\""),
              here);
        }
        if (g.transitions_.size() >= std::numeric_limits<int16_t>::max()) {
          return ErrorIn(tree, Field(t, "token"), -1, "too many transitions",
                         here);
        }
        slot = static_cast<int16_t>(g.transitions_.size());
        g.transitions_.push_back(Grammar::Transition{to, effects});
      }
    }
    return absl::OkStatus();
  }

  const GrammarProto& proto_;
  const TextFormat::ParseInfoTree& locations_;
  absl::string_view source_;
  absl::flat_hash_map<std::string, int> name_ids_;
  absl::flat_hash_map<std::string, bool> valued_names_;
};

namespace {

uint8_t EffectBit(EffectProto effect) {
  switch (effect) {
    case ::diverlink::grammar::BEGIN_INSTRUCTION:
      return kBeginInstruction;
    case ::diverlink::grammar::BEGIN_CLAUSE:
      return kBeginClause;
    case ::diverlink::grammar::SET_DURATION:
      return kSetDuration;
    case ::diverlink::grammar::SET_PROGRAM:
      return kSetProgram;
    case ::diverlink::grammar::SET_PARAMETER:
      return kSetParameter;
    case ::diverlink::grammar::SET_ACTION:
      return kSetAction;
    case ::diverlink::grammar::EMIT:
      return kEmit;
    default:
      return 0;
  }
}

}  // namespace

absl::StatusOr<std::shared_ptr<const Grammar>> Grammar::Parse(
    absl::string_view text, absl::string_view source) {
  GrammarProto proto;
  TextFormat::ParseInfoTree locations;
  if (absl::Status s = ParseTextProto(text, source, proto, &locations);
      !s.ok()) {
    return s;
  }
  return GrammarBuilder(proto, locations, source).Build();
}

absl::StatusOr<std::shared_ptr<const Grammar>> Grammar::LoadFile(
    const std::string& path) {
  std::string text;
  if (absl::Status s = ReadTextFile(path, text); !s.ok()) {
    return absl::NotFoundError(absl::StrCat("grammar: ", s.message()));
  }
  return Parse(text, path);
}

}  // namespace diverlink::fsm
