// SPDX-License-Identifier: Apache-2.0
//
// How water changes what the camera sees, after Akkaynak & Treibitz (CVPR
// 2018; ../shared/spec/water.md), per colour channel c at range z:
//
//   I_c = E_c * albedo_c * exp(-beta_D_c * z) + B_c * (1 - exp(-beta_B_c * z))
//
// E is the light reaching the scene at its depth (daylight that lost its red
// on the way down), beta_D and beta_B are the (different) wideband
// attenuation and backscatter coefficients, B the veiling light of the water
// far away. The presets take their coefficients from the literature (pure
// water absorption, Jerlov water types), not from fits to real frames.

#ifndef DIVERLINK_SIM_WATER_H_
#define DIVERLINK_SIM_WATER_H_

#include <cstdint>
#include <string>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "opencv2/core.hpp"

namespace diverlink::sim {

// All colours are BGR.
struct Water {
  cv::Vec3f illumination{1, 1, 1};             // E: light at the scene.
  cv::Vec3f attenuation{0.05f, 0.08f, 0.4f};   // beta_D, per metre.
  cv::Vec3f backscatter{0.04f, 0.04f, 0.03f};  // beta_B, per metre.
  cv::Vec3f veiling_light{0.8f, 0.55f, 0.1f};  // B.
  // Rays longer than this see only veiling light (open water).
  float max_range_m = 40.0f;
};

// The colour of a surface of `albedo` seen through `range_m` of water.
cv::Vec3f SeenThroughWater(const Water& water, const cv::Vec3f& albedo,
                           float range_m);

enum class Preset {
  kPool,   // Nearly clear, shallow, lit from above: cyan cast, tiles.
  kReef,   // Clear oceanic water (Jerlov II) at ~8 m: blue, red gone.
  kMurky,  // Coastal water (Jerlov ~5C): green-brown, a few metres' sight.
};

absl::string_view PresetName(Preset preset);
// "pool", "reef" or "murky"; INVALID_ARGUMENT otherwise.
absl::StatusOr<Preset> PresetFromName(absl::string_view name);

// The water of a preset with its parameters drawn, from `seed`, within the
// preset's natural range (depth, turbidity, light).
Water MakeWater(Preset preset, uint64_t seed);

}  // namespace diverlink::sim

#endif  // DIVERLINK_SIM_WATER_H_
