// SPDX-License-Identifier: Apache-2.0

#include "sim/water.h"

#include <cmath>
#include <random>

#include "absl/strings/str_cat.h"

namespace diverlink::sim {
namespace {

cv::Vec3f Exp(const cv::Vec3f& v) {
  return {std::exp(v[0]), std::exp(v[1]), std::exp(v[2])};
}

// Daylight after `depth_m` of water with diffuse attenuation `kd` (BGR).
cv::Vec3f DaylightAt(float depth_m, const cv::Vec3f& kd) {
  return Exp(-kd * depth_m);
}

}  // namespace

cv::Vec3f SeenThroughWater(const Water& w, const cv::Vec3f& albedo,
                           float range_m) {
  if (range_m >= w.max_range_m) return w.veiling_light;
  const cv::Vec3f direct = Exp(-w.attenuation * range_m);
  const cv::Vec3f scatter = Exp(-w.backscatter * range_m);
  cv::Vec3f out;
  for (int c = 0; c < 3; ++c) {
    out[c] = w.illumination[c] * albedo[c] * direct[c] +
             w.veiling_light[c] * (1.0f - scatter[c]);
  }
  return out;
}

absl::string_view PresetName(Preset preset) {
  switch (preset) {
    case Preset::kPool:
      return "pool";
    case Preset::kReef:
      return "reef";
    case Preset::kMurky:
      return "murky";
  }
  return "pool";
}

absl::StatusOr<Preset> PresetFromName(absl::string_view name) {
  for (Preset p : {Preset::kPool, Preset::kReef, Preset::kMurky}) {
    if (name == PresetName(p)) return p;
  }
  return absl::InvalidArgumentError(absl::StrCat(
      "unknown water preset \"", name, "\" (known: pool, reef, murky)"));
}

Water MakeWater(Preset preset, uint64_t seed) {
  std::mt19937_64 rng(seed ^ 0x9e3779b97f4a7c15ull);
  auto uniform = [&rng](float lo, float hi) {
    return std::uniform_real_distribution<float>(lo, hi)(rng);
  };
  Water w;
  switch (preset) {
    case Preset::kPool: {
      // Pure water (Pope & Fry: 0.009, 0.056, 0.34 per m at 450, 550,
      // 650 nm) plus a little scattering; 1-3 m deep, bright daylight.
      const float turbidity = uniform(0.0f, 0.04f);
      w.attenuation =
          cv::Vec3f(0.03f, 0.07f, 0.36f) + cv::Vec3f::all(turbidity);
      w.backscatter =
          cv::Vec3f(0.05f, 0.05f, 0.03f) + cv::Vec3f::all(turbidity);
      w.illumination =
          DaylightAt(uniform(1.0f, 3.0f), w.attenuation) * uniform(0.9f, 1.1f);
      // Scattered daylight: blue and green, hardly any red (b / c).
      w.veiling_light = cv::Vec3f(0.82f, 0.62f, 0.12f) * uniform(0.85f, 1.05f);
      w.max_range_m = 60.0f;
      break;
    }
    case Preset::kReef: {
      const float depth = uniform(5.0f, 12.0f);
      w.attenuation =
          cv::Vec3f(0.04f, 0.09f, 0.42f) + cv::Vec3f::all(uniform(0.0f, 0.03f));
      w.backscatter = cv::Vec3f(0.05f, 0.04f, 0.02f);
      w.illumination =
          DaylightAt(depth, cv::Vec3f(0.03f, 0.07f, 0.40f)) * 1.15f;
      w.veiling_light =
          cv::Vec3f(0.55f, 0.30f, 0.02f)
              .mul(DaylightAt(depth * 0.5f, cv::Vec3f(0.02f, 0.05f, 0.3f)));
      w.max_range_m = 30.0f;
      break;
    }
    case Preset::kMurky: {
      // Dissolved organic matter absorbs blue: green-brown, short sight.
      const float turbidity = uniform(0.0f, 0.2f);
      w.attenuation = cv::Vec3f(0.5f, 0.3f, 0.6f) + cv::Vec3f::all(turbidity);
      w.backscatter = cv::Vec3f(0.25f, 0.3f, 0.2f) + cv::Vec3f::all(turbidity);
      w.illumination =
          DaylightAt(uniform(3.0f, 8.0f), cv::Vec3f(0.35f, 0.18f, 0.45f));
      w.veiling_light = cv::Vec3f(0.22f, 0.38f, 0.26f) * uniform(0.7f, 1.1f);
      w.max_range_m = 12.0f;
      break;
    }
  }
  return w;
}

}  // namespace diverlink::sim
