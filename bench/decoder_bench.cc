// SPDX-License-Identifier: Apache-2.0
//
// Frames per second of the instruction decoder on one core: fsm::Decoder on
// the built-in default grammar, hold 10, fed a precomputed stream of
// observations. No gRPC, no protobuf and no image work is timed.
//
//   BM_DecoderObserve         the scripted six test instructions
//                             (client/scripted_session.h): each token held
//                             12 frames, 3 transition frames (no hands, a
//                             wrong pair, no hands) before it; 420 frames
//                             and 6 instructions per cycle.
//   BM_DecoderObserveNoHands  every frame "no token" (the common case
//                             between instructions).
//
// Capture time advances 100 ms per frame (10 fps camera) and never goes
// back, across cycles too.

#include <cstdint>
#include <cstdio>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/time/time.h"
#include "benchmark/benchmark.h"
#include "client/scripted_session.h"
#include "fsm/builtin_grammars.h"
#include "fsm/decoder.h"
#include "fsm/grammar.h"

namespace diverlink::fsm {
namespace {

constexpr int kHoldFrames = 10;
constexpr absl::Duration kFramePeriod = absl::Milliseconds(100);

// The observation stream of one cycle and what it must decode to.
struct ObservationStream {
  std::vector<std::optional<GesturePair>> frames;
  std::vector<std::string> expected_texts;
};

// The decoder's view of an API token, as the server converts it (API values
// are class id + 1; an unseen hand means no token).
std::optional<GesturePair> ToObservation(const v1::GestureToken& token) {
  if (token.left() == v1::GESTURE_UNSPECIFIED ||
      token.right() == v1::GESTURE_UNSPECIFIED) {
    return std::nullopt;
  }
  return GesturePair{static_cast<Gesture>(token.left() - 1),
                     static_cast<Gesture>(token.right() - 1)};
}

ObservationStream MakeScriptedStream() {
  const std::vector<client::ScriptedInstruction> script =
      client::SixTestInstructions();
  client::ScriptOptions options;
  options.hold_frames = kHoldFrames;
  ObservationStream stream;
  for (const v1::Frame& frame : client::ScriptFrames(script, options)) {
    stream.frames.push_back(frame.has_client_token()
                                ? ToObservation(frame.client_token())
                                : std::nullopt);
  }
  for (const client::ScriptedInstruction& i : script) {
    stream.expected_texts.push_back(i.expected_text);
  }
  return stream;
}

std::shared_ptr<const Grammar> DefaultGrammar() {
  auto grammar = LoadBuiltinGrammar("default");
  if (!grammar.ok()) {
    std::fprintf(stderr, "decoder_bench: %s\n",
                 grammar.status().ToString().c_str());
    return nullptr;
  }
  return *std::move(grammar);
}

// Feeds `cycles` cycles of `stream` to a fresh decoder and checks that each
// cycle emits exactly the expected instructions, in order. Returns an error
// message, empty when all is well.
std::string CheckStream(std::shared_ptr<const Grammar> grammar,
                        const ObservationStream& stream, int cycles) {
  Decoder decoder(std::move(grammar),
                  DecoderOptions{.hold_frames = kHoldFrames});
  absl::Time now = absl::FromUnixSeconds(1'000'000);
  std::vector<std::string> texts;
  for (int c = 0; c < cycles; ++c) {
    for (const std::optional<GesturePair>& observation : stream.frames) {
      const Step step = decoder.Observe(observation, now);
      now += kFramePeriod;
      if (step.emitted) texts.push_back(step.emitted->Text());
    }
  }
  std::vector<std::string> expected;
  for (int c = 0; c < cycles; ++c) {
    expected.insert(expected.end(), stream.expected_texts.begin(),
                    stream.expected_texts.end());
  }
  if (texts == expected) return "";
  std::string message = "the scripted stream did not decode as expected; got:";
  for (const std::string& t : texts) message += " [" + t + "]";
  return message;
}

void BM_DecoderObserve(benchmark::State& state) {
  std::shared_ptr<const Grammar> grammar = DefaultGrammar();
  if (!grammar) {
    state.SkipWithError("cannot load the default grammar");
    return;
  }
  const ObservationStream stream = MakeScriptedStream();
  // Outside timing: the stream really makes the decoder work (6
  // instructions per cycle, and a second cycle after the first).
  if (const std::string error = CheckStream(grammar, stream, 2);
      !error.empty()) {
    state.SkipWithError(error.c_str());
    return;
  }

  Decoder decoder(grammar, DecoderOptions{.hold_frames = kHoldFrames});
  const size_t n = stream.frames.size();
  size_t i = 0;
  absl::Time now = absl::FromUnixSeconds(1'000'000);
  for (auto _ : state) {
    Step step = decoder.Observe(stream.frames[i], now);
    benchmark::DoNotOptimize(step);
    now += kFramePeriod;
    if (++i == n) i = 0;
  }

  // Every full cycle emitted its 6 instructions; a partial cycle, no more.
  const uint64_t frames = static_cast<uint64_t>(state.iterations());
  const uint64_t per_cycle = stream.expected_texts.size();
  const uint64_t low = frames / n * per_cycle;
  const uint64_t emitted = decoder.instructions_emitted();
  if (emitted < low || emitted > low + per_cycle) {
    state.SkipWithError(
        "the timed decoder emitted an unexpected number of "
        "instructions");
    return;
  }
  state.SetItemsProcessed(state.iterations());
  state.counters["frames_per_cycle"] = static_cast<double>(n);
  state.counters["instructions"] = benchmark::Counter(
      static_cast<double>(emitted), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_DecoderObserve);

void BM_DecoderObserveNoHands(benchmark::State& state) {
  std::shared_ptr<const Grammar> grammar = DefaultGrammar();
  if (!grammar) {
    state.SkipWithError("cannot load the default grammar");
    return;
  }
  Decoder decoder(grammar, DecoderOptions{.hold_frames = kHoldFrames});
  const std::optional<GesturePair> no_hands;
  absl::Time now = absl::FromUnixSeconds(1'000'000);
  for (auto _ : state) {
    Step step = decoder.Observe(no_hands, now);
    benchmark::DoNotOptimize(step);
    now += kFramePeriod;
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_DecoderObserveNoHands);

}  // namespace
}  // namespace diverlink::fsm

BENCHMARK_MAIN();
