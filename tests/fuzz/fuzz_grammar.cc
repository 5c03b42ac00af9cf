// SPDX-License-Identifier: Apache-2.0
//
// libFuzzer target: arbitrary text as a grammar file. Parse must return a
// grammar or an error, never crash; a grammar it accepts must then run in
// a decoder over every gesture pair without breaking its own invariants.

#include <cstdint>
#include <cstdlib>

#include "absl/strings/string_view.h"
#include "fsm/decoder.h"
#include "fsm/grammar.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using diverlink::fsm::Gesture;
  const absl::string_view text(reinterpret_cast<const char*>(data), size);
  auto grammar = diverlink::fsm::Grammar::Parse(text, "fuzz");
  if (!grammar.ok()) {
    if (grammar.status().message().empty()) std::abort();
    return 0;
  }
  diverlink::fsm::DecoderOptions options;
  options.hold_frames = 1;
  diverlink::fsm::Decoder decoder(*grammar, options);
  absl::Time t = absl::UnixEpoch();
  for (int l = 0; l < diverlink::fsm::kGestureCount; ++l) {
    for (int r = 0; r < diverlink::fsm::kGestureCount; ++r) {
      t += absl::Milliseconds(100);
      const diverlink::fsm::Step step =
          decoder.Observe(diverlink::fsm::GesturePair{static_cast<Gesture>(l),
                                                      static_cast<Gesture>(r)},
                          t);
      if (step.event_count < 0 || step.event_count > 3) std::abort();
      if (step.emitted != nullptr && step.emitted->Text().empty()) std::abort();
    }
  }
  return 0;
}
