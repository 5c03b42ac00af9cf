// SPDX-License-Identifier: Apache-2.0

#include "sim/dataset.h"

#include <array>
#include <random>

#include "absl/strings/str_cat.h"

namespace diverlink::sim {
namespace {

void SetVec(Vec3* v, float x, float y, float z) {
  v->set_x(x);
  v->set_y(y);
  v->set_z(z);
}

}  // namespace

std::string RandomInstruction(uint64_t seed) {
  std::mt19937_64 rng(seed);
  auto pick = [&rng](int n) {
    return std::uniform_int_distribution<int>(0, n - 1)(rng);
  };
  auto digit = [&pick] { return absl::StrCat(" ", pick(6)); };
  auto snap = [&] { return absl::StrCat("SNAP", pick(2) ? digit() : ""); };
  constexpr std::array<const char*, 6> kTasks = {"HOVER", "FOLLOW", "LEFT",
                                                 "RIGHT", "UP",     "DOWN"};
  constexpr std::array<const char*, 3> kChanges = {"INCREASE", "DECREASE",
                                                   "DEFAULT"};
  auto switch_clause = [&]() -> std::string {
    switch (pick(4)) {  // Half of them tasks: there are six.
      case 0:
      case 1:
        return absl::StrCat(kTasks[pick(6)], pick(2) ? digit() : "");
      case 2:
        return absl::StrCat("EXEC", digit());
      default:
        return snap();
    }
  };
  auto reconf_clause = [&]() -> std::string {
    if (pick(4) == 0) return snap();
    return absl::StrCat("PARAM", digit(), " ", kChanges[pick(3)]);
  };
  std::string instruction = pick(2) ? absl::StrCat("STOP ", switch_clause())
                                    : absl::StrCat("CONTD ", reconf_clause());
  if (pick(3) == 0) {
    absl::StrAppend(&instruction, " AND ",
                    pick(2) ? switch_clause() : reconf_clause());
  }
  return absl::StrCat(instruction, " GO");
}

SeedRange SeedsOf(Split split) {
  switch (split) {
    case Split::kTrain:
      return {1'000'000, 1'000'000};
    case Split::kVal:
      return {2'000'000, 100'000};
    case Split::kTest:
      return {9'000'000, 100'000};
  }
  return {0, 0};
}

absl::StatusOr<Split> SplitFromName(absl::string_view name) {
  if (name == "train") return Split::kTrain;
  if (name == "val") return Split::kVal;
  if (name == "test") return Split::kTest;
  return absl::InvalidArgumentError(
      absl::StrCat("unknown split \"", name, "\" (known: train, val, test)"));
}

absl::StatusOr<EpisodeKind> EpisodeKindFromName(absl::string_view name) {
  if (name == "swimmer") return EpisodeKind::kSwimmer;
  if (name == "signer") return EpisodeKind::kSigner;
  if (name == "empty") return EpisodeKind::kEmpty;
  return absl::InvalidArgumentError(absl::StrCat(
      "unknown episode kind \"", name, "\" (known: swimmer, signer, empty)"));
}

absl::StatusOr<Scenario> EpisodeScenario(EpisodeKind kind, Split split,
                                         uint64_t index, int frames, int width,
                                         int height) {
  const SeedRange range = SeedsOf(split);
  if (index >= range.count) {
    return absl::InvalidArgumentError(absl::StrCat(
        "episode ", index, " is outside the split's ", range.count, " seeds"));
  }
  const uint64_t seed = range.first + index;
  std::mt19937_64 rng(seed * 0xd1342543de82ef95ull + 7);
  auto uniform = [&rng](float lo, float hi) {
    return std::uniform_real_distribution<float>(lo, hi)(rng);
  };
  Scenario s;
  s.set_seed(seed);
  s.set_frames(frames);
  s.set_fps(kind == EpisodeKind::kSigner ? uniform(10, 15) : uniform(8, 30));
  s.set_width(width);
  s.set_height(height);
  const float pick = uniform(0, 1);
  s.set_preset(pick < 0.5f ? "pool" : pick < 0.8f ? "reef" : "murky");
  CameraSpec* cam = s.mutable_camera();
  cam->set_horizontal_fov_deg(uniform(60, 90));

  if (kind != EpisodeKind::kSigner) {
    const bool swimmer = kind == EpisodeKind::kSwimmer;
    s.set_name(absl::StrCat(swimmer ? "swimmer-" : "empty-", seed));
    // Looking forward, up (a robot below the diver, as in the pool footage)
    // or down.
    const float look = uniform(0, 1);
    cam->set_pitch_deg(look < 0.6f   ? uniform(-10, 15)
                       : look < 0.9f ? uniform(15, 40)
                                     : uniform(-40, -15));
    cam->set_roll_deg(uniform(-8, 8));
    SetVec(cam->mutable_position(), 0, 0, -uniform(1.0f, 2.5f));
    if (swimmer) {
      Swimmer* sw = s.add_swimmer();
      const float ahead = uniform(1.5f, 7.0f);
      const float pitch = cam->pitch_deg() * static_cast<float>(M_PI) / 180.0f;
      SetVec(
          sw->mutable_start(), uniform(-1.0f, 1.0f), ahead,
          cam->position().z() + ahead * std::tan(pitch) + uniform(-0.4f, 0.4f));
      sw->set_heading_deg(uniform(0, 1) < 0.6f ? uniform(-25, 25)
                                               : uniform(-180, 180));
      sw->set_speed_mps(uniform(0.2f, 0.7f));
      sw->set_path(
          static_cast<Path>(std::uniform_int_distribution<int>(0, 3)(rng)));
      sw->set_kick_hz(std::uniform_int_distribution<int>(0, 7)(rng) == 0
                          ? (uniform(0, 1) < 0.5f ? uniform(0.2f, 0.7f)
                                                  : uniform(2.6f, 4.0f))
                          : uniform(1.0f, 2.0f));
    }
    // Diver-free scenes show more robots: the detector's other class.
    if (uniform(0, 1) < (swimmer ? 0.25f : 0.6f)) {
      RobotSpec* r = s.add_robot();
      SetVec(r->mutable_start(), uniform(-2, 2), uniform(2, 6),
             cam->position().z() + uniform(-1, 1));
      r->set_heading_deg(uniform(-180, 180));
    }
    if (uniform(0, 1) < 0.3f)
      s.set_fish(std::uniform_int_distribution<int>(3, 12)(rng));
    if (uniform(0, 1) < 0.3f) {
      FlickerSpec* f = s.add_flicker();
      SetVec(f->mutable_position(), uniform(-2, 2), uniform(2, 6),
             cam->position().z() + uniform(-1, 1));
      f->set_frequency_hz(uniform(0, 1) < 0.3f
                              ? 0.0f
                              : (uniform(0, 1) < 0.5f ? uniform(0.2f, 0.8f)
                                                      : uniform(2.5f, 6.0f)));
    }
  } else {
    s.set_name(absl::StrCat("signer-", seed));
    cam->set_pitch_deg(uniform(-8, 8));
    cam->set_roll_deg(uniform(-5, 5));
    SetVec(cam->mutable_position(), 0, 0, -uniform(1.0f, 2.5f));
    Signer* si = s.add_signer();
    si->set_distance_m(uniform(1.0f, 4.0f));
    si->set_lateral_m(uniform(-0.4f, 0.4f));
    si->set_height_m(uniform(-0.2f, 0.2f));
    si->set_instruction(RandomInstruction(rng()));
    si->set_hold_frames(std::uniform_int_distribution<int>(10, 20)(rng));
    si->set_transition_frames(std::uniform_int_distribution<int>(2, 8)(rng));
    si->set_lead_in_frames(std::uniform_int_distribution<int>(0, 10)(rng));
    si->set_jitter(uniform(0.1f, 0.6f));
    si->set_gloves(uniform(0, 1) < 0.2f);
  }
  return s;
}

}  // namespace diverlink::sim
