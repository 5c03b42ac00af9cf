// SPDX-License-Identifier: Apache-2.0
//
// libFuzzer target: the decoder fed an arbitrary token stream. The first
// byte picks the grammar (default or menu) and the hold; each later byte is
// a frame: 0-99 a gesture pair (left = b / 10, right = b % 10), 100-254 no
// hands, 255 a minute's gap (abandoning what was half signed). Invariants:
// at most three events a frame, instruction ids count up from 1 without
// gaps, and every emitted instruction has text and tokens.

#include <cstdint>
#include <cstdlib>

#include "fsm/builtin_grammars.h"
#include "fsm/decoder.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using diverlink::fsm::Gesture;
  if (size == 0) return 0;
  static const auto default_grammar =
      *diverlink::fsm::LoadBuiltinGrammar("default");
  static const auto menu_grammar = *diverlink::fsm::LoadBuiltinGrammar("menu");
  diverlink::fsm::DecoderOptions options;
  options.hold_frames = 1 + (data[0] & 7);
  diverlink::fsm::Decoder decoder(
      (data[0] & 8) ? menu_grammar : default_grammar, options);
  absl::Time t = absl::UnixEpoch();
  uint64_t next_id = 1;
  for (size_t i = 1; i < size; ++i) {
    const uint8_t b = data[i];
    t += b == 255 ? absl::Seconds(60) : absl::Milliseconds(100);
    std::optional<diverlink::fsm::GesturePair> seen;
    if (b < 100) {
      seen = diverlink::fsm::GesturePair{static_cast<Gesture>(b / 10),
                                         static_cast<Gesture>(b % 10)};
    }
    const diverlink::fsm::Step step = decoder.Observe(seen, t);
    if (step.event_count < 0 || step.event_count > 3) std::abort();
    if (step.emitted != nullptr) {
      if (step.emitted->id != next_id++) std::abort();
      if (step.emitted->Text().empty() || step.emitted->tokens.empty())
        std::abort();
    }
  }
  return 0;
}
