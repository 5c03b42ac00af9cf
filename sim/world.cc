// SPDX-License-Identifier: Apache-2.0

#include "sim/world.h"

#include <array>
#include <random>

namespace diverlink::sim {

Environment MakeEnvironment(Preset preset, uint64_t seed) {
  std::mt19937_64 rng(seed * 0x2545f4914f6cdd1dull + 17);
  auto uniform = [&rng](float lo, float hi) {
    return std::uniform_real_distribution<float>(lo, hi)(rng);
  };
  Environment env;
  env.preset = preset;
  env.seed = seed;
  env.water = MakeWater(preset, seed);
  switch (preset) {
    case Preset::kPool:
      env.floor = Floor::kPoolTiles;
      env.floor_depth_m = uniform(1.8f, 4.0f);
      env.pool_half_width_m = uniform(5.0f, 12.0f);
      env.pool_far_wall_m = uniform(15.0f, 50.0f);
      env.caustics = uniform(0.4f, 1.0f);
      env.marine_snow = static_cast<int>(uniform(0, 20));
      env.light_flicker = uniform(0.0f, 0.05f);
      env.sensor_noise = uniform(0.005f, 0.02f);
      break;
    case Preset::kReef: {
      constexpr std::array<Floor, 3> kFloors = {Floor::kSand, Floor::kRock,
                                                Floor::kCoral};
      env.floor = kFloors[std::uniform_int_distribution<int>(0, 2)(rng)];
      env.floor_depth_m = uniform(3.0f, 10.0f);
      env.caustics = uniform(0.0f, 0.5f);
      env.marine_snow = static_cast<int>(uniform(20, 120));
      env.light_flicker = uniform(0.0f, 0.08f);
      env.sensor_noise = uniform(0.01f, 0.03f);
      break;
    }
    case Preset::kMurky:
      env.floor = uniform(0, 1) < 0.5f ? Floor::kSand : Floor::kRock;
      env.floor_depth_m = uniform(2.0f, 6.0f);
      env.caustics = 0.0f;
      env.marine_snow = static_cast<int>(uniform(100, 400));
      env.light_flicker = uniform(0.0f, 0.05f);
      env.sensor_noise = uniform(0.02f, 0.05f);
      break;
  }
  env.jpeg_quality = static_cast<int>(uniform(60, 95));
  env.white_balance = uniform(0.3f, 0.8f);
  // A third of the episodes shake a little.
  if (uniform(0, 1) < 0.3f) {
    env.motion_blur_px = uniform(1.5f, 4.0f);
    env.motion_blur_angle = uniform(0.0f, 3.1416f);
  }
  return env;
}

DiverLook RandomDiverLook(uint64_t seed) {
  std::mt19937_64 rng(seed * 0x9e3779b97f4a7c15ull + 3);
  // BGR reflectances of black, blue, yellow and white gear.
  const std::array<cv::Vec3f, 4> kGear = {
      cv::Vec3f(0.04f, 0.04f, 0.04f), cv::Vec3f(0.55f, 0.25f, 0.08f),
      cv::Vec3f(0.05f, 0.75f, 0.85f), cv::Vec3f(0.85f, 0.85f, 0.85f)};
  // Skin tones from light to dark (BGR).
  const std::array<cv::Vec3f, 4> kSkin = {
      cv::Vec3f(0.55f, 0.65f, 0.85f), cv::Vec3f(0.42f, 0.55f, 0.75f),
      cv::Vec3f(0.30f, 0.42f, 0.60f), cv::Vec3f(0.18f, 0.26f, 0.40f)};
  std::uniform_int_distribution<int> pick(0, 3);
  DiverLook look;
  // Most suits are black; fins take any of the four colours.
  look.suit = std::uniform_real_distribution<float>(0, 1)(rng) < 0.7f
                  ? kGear[0]
                  : kGear[pick(rng)];
  look.fins = kGear[pick(rng)];
  look.skin = kSkin[pick(rng)];
  look.tank = std::uniform_real_distribution<float>(0, 1)(rng) < 0.5f
                  ? cv::Vec3f(0.6f, 0.6f, 0.62f)
                  : kGear[pick(rng)];
  look.gloves = std::uniform_real_distribution<float>(0, 1)(rng) < 0.2f;
  look.glove = kGear[pick(rng)];
  return look;
}

}  // namespace diverlink::sim
