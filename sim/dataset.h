// SPDX-License-Identifier: Apache-2.0
//
// Data sets from disjoint seed ranges: every episode of a split is a random
// scenario drawn from its seed, so train, val and test never share a scene.
// The test range is reserved for evaluation: no model is trained or tuned on
// it (docs/sim.md).

#ifndef DIVERLINK_SIM_DATASET_H_
#define DIVERLINK_SIM_DATASET_H_

#include <cstdint>
#include <string>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "sim/scenario.pb.h"

namespace diverlink::sim {

enum class Split { kTrain, kVal, kTest };

struct SeedRange {
  uint64_t first;
  uint64_t count;
};

// Train: 1,000,000 + [0, 1,000,000); val: 2,000,000 + [0, 100,000);
// test (reserved): 9,000,000 + [0, 100,000).
SeedRange SeedsOf(Split split);

absl::StatusOr<Split> SplitFromName(absl::string_view name);

enum class EpisodeKind {
  kSwimmer,  // A diver swimming, kicking at 1-2 Hz (1 in 8: outside the
             // band, as an MDPM negative), with distractors.
  kSigner,   // A diver facing the camera signing an instruction
             // (RandomInstruction).
  kEmpty,    // The swimmer's scene without a diver: water, robots, fish and
             // flickers (negatives for detectors).
};

absl::StatusOr<EpisodeKind> EpisodeKindFromName(absl::string_view name);

// A well-formed instruction of the default grammar drawn from `seed`, in
// InstructionTokens' words (e.g. "CONTD PARAM 4 INCREASE AND SNAP 2 GO"):
// every task, program and parameter number and duration can come up, so
// signers' episodes show all ten gestures.
std::string RandomInstruction(uint64_t seed);

// The scenario of episode `index` of `split` (its seed is the split's first
// seed plus index). INVALID_ARGUMENT when index is outside the range.
absl::StatusOr<Scenario> EpisodeScenario(EpisodeKind kind, Split split,
                                         uint64_t index, int frames, int width,
                                         int height);

}  // namespace diverlink::sim

#endif  // DIVERLINK_SIM_DATASET_H_
