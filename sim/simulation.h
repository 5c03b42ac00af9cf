// SPDX-License-Identifier: Apache-2.0
//
// Plays a scenario (schema sim/scenario.proto): the world state of each
// frame, deterministic in the scenario and its seed. Swimmers follow their
// paths with a flutter kick, signers show an instruction's gesture tokens
// with holds and transition frames, robots cruise, fish school, flickers
// blink.
//
// Not thread-safe; At() may be called for any frame in any order.

#ifndef DIVERLINK_SIM_SIMULATION_H_
#define DIVERLINK_SIM_SIMULATION_H_

#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "fsm/grammar.h"
#include "sim/camera.h"
#include "sim/scenario.pb.h"
#include "sim/world.h"

namespace diverlink::sim {

// One token of a signer's script, with the frames it covers.
struct ScriptedToken {
  std::string name;  // e.g. "NUM 5".
  fsm::GesturePair pair;
  int first_frame;
  int last_frame;  // Inclusive.
};

// The gesture pairs of an instruction in the default grammar's tokens, e.g.
// "STOP HOVER 5 GO". INVALID_ARGUMENT naming an unknown word.
absl::StatusOr<std::vector<std::pair<std::string, fsm::GesturePair>>>
InstructionTokens(const std::string& instruction);

class Simulation {
 public:
  // INVALID_ARGUMENT for an unknown preset, bad sizes or an instruction that
  // does not parse.
  static absl::StatusOr<Simulation> Create(const Scenario& scenario);

  // Reads a scenario file; errors carry path:line:column.
  static absl::StatusOr<Scenario> LoadScenario(const std::string& path);

  const Scenario& scenario() const { return scenario_; }
  const Environment& environment() const { return env_; }
  const Intrinsics& intrinsics() const { return k_; }
  int frames() const { return scenario_.frames(); }
  double fps() const { return scenario_.fps(); }
  // Each signing diver's script: one vector per signer, then one per
  // swimmer that signs after swimming, in scenario order.
  const std::vector<std::vector<ScriptedToken>>& scripts() const {
    return scripts_;
  }

  // The world at `frame` seen by the scenario's fixed camera.
  WorldState At(int frame) const { return At(frame, camera_); }
  // The world at `frame` seen by a camera that moves (a robot's): signing
  // divers face it. Deterministic in the frame and the camera.
  WorldState At(int frame, const CameraPose& camera) const;
  // The scenario's own camera.
  const CameraPose& camera() const { return camera_; }

 private:
  // A signing diver's cards (card mode): the cards of each token of its
  // script, the board and marker sizes.
  struct CardPlan {
    bool enabled = false;
    float card_size_m = 0;
    float marker_size_m = 0;
    std::vector<std::vector<HeldCard>> per_token;
  };
  static absl::StatusOr<CardPlan> MakeCardPlan(
      const std::string& mode, float card_size_m,
      const std::vector<ScriptedToken>& script);
  // Card mode at `frame`: the held token's cards, or between tokens the
  // cards turned away (when Sign moved the hands through random shapes) or
  // lowered (when it dropped them); `seed` draws the turn.
  static void ShowCards(const CardPlan& plan,
                        const std::vector<ScriptedToken>& script, int frame,
                        uint64_t seed, Diver& d);

  struct SwimmerPlan {
    Diver diver;
    Eigen::Vector3f start;
    float heading, speed;
    Path path;
    float curve_rate;         // S-curve and turning.
    std::vector<float> walk;  // Random-walk heading changes per second.
    // Swimmers that sign afterwards: when they stop, how long they turn,
    // their script's index in scripts_ and their pose jitter.
    std::optional<float> stop_s;
    float turn_s = 3;
    float approach_m = 0;
    int script = -1;
    float jitter = 0.3f;
    CardPlan cards;
  };

  // Position and heading of a swimmer after `seconds` of swimming.
  static void Swim(const SwimmerPlan& p, float seconds, Eigen::Vector3f& pos,
                   float& heading);
  // The hands of signing diver `d` at `frame` from `script`, with jitter
  // drawn from `seed`; between tokens they move through random shapes.
  // Returns false after the script's last token (arms relaxed then).
  static bool Sign(const std::vector<ScriptedToken>& script, int frame,
                   float jitter, uint64_t seed, Diver& d);
  struct SignerPlan {
    Diver diver;
    float jitter;
    CardPlan cards;
  };

  Simulation() = default;

  Scenario scenario_;
  Environment env_;
  Intrinsics k_;
  CameraPose camera_;
  std::vector<SwimmerPlan> swimmers_;
  std::vector<SignerPlan> signers_;
  std::vector<std::vector<ScriptedToken>> scripts_;
  std::vector<Robot> robots_;
  std::vector<float> robot_speeds_;
  std::vector<Fish> fish_;
  std::vector<Flicker> flickers_;
};

}  // namespace diverlink::sim

#endif  // DIVERLINK_SIM_SIMULATION_H_
