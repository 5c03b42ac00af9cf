// SPDX-License-Identifier: Apache-2.0
//
// The state of the simulated world at one instant: where the camera is, and
// where every actor is and what it is doing. The renderer draws a
// WorldState; a scenario (sim/scenario.h) or a closed-loop simulation
// produces one per frame.

#ifndef DIVERLINK_SIM_WORLD_H_
#define DIVERLINK_SIM_WORLD_H_

#include <Eigen/Core>
#include <cstdint>
#include <optional>
#include <vector>

#include "fsm/grammar.h"
#include "opencv2/core.hpp"
#include "sim/camera.h"
#include "sim/water.h"

namespace diverlink::sim {

enum class Floor { kPoolTiles, kSand, kRock, kCoral };

// The static surroundings of a scene.
struct Environment {
  Preset preset = Preset::kPool;
  Water water;
  Floor floor = Floor::kPoolTiles;
  float floor_depth_m = 2.5f;  // The floor is the plane z = -floor_depth_m.
  // Pool walls at x = +-pool_half_width_m and y = pool_far_wall_m (pools
  // only; open water has none).
  float pool_half_width_m = 6.0f;
  float pool_far_wall_m = 25.0f;
  // Effects.
  float caustics = 0.0f;       // Strength of floor caustics, 0-1.
  int marine_snow = 0;         // Particles in view per frame.
  float light_flicker = 0.0f;  // Amplitude of slow global light change.
  float sensor_noise = 0.01f;  // Std-dev of additive noise, 0-1 scale.
  int jpeg_quality = 0;        // Re-encode as JPEG at this quality; 0: no.
  // How far the camera's automatic white balance pulls the background's
  // mean colour towards grey (0: not at all, 1: fully), as cameras do.
  float white_balance = 0.0f;
  // Motion blur of camera shake: a streak this long (pixels) at this angle
  // (radians); 0: none.
  float motion_blur_px = 0.0f;
  float motion_blur_angle = 0.0f;
  uint64_t seed = 1;
};

// An environment of `preset` with everything drawn from `seed`.
Environment MakeEnvironment(Preset preset, uint64_t seed);

// Colours are BGR reflectances in [0, 1].
struct DiverLook {
  cv::Vec3f suit{0.05f, 0.05f, 0.05f};
  cv::Vec3f fins{0.05f, 0.05f, 0.05f};
  cv::Vec3f skin{0.45f, 0.55f, 0.75f};
  cv::Vec3f tank{0.6f, 0.6f, 0.62f};
  bool gloves = false;
  cv::Vec3f glove{0.08f, 0.08f, 0.08f};
};

// Suit and fin colours of the real footage: black, blue, yellow, white.
DiverLook RandomDiverLook(uint64_t seed);

// A fiducial-marker card held up to the camera (a signer's card mode,
// docs/markers.md): a white board with the marker's black square in its
// middle.
struct HeldCard {
  int marker_id = 0;
  // The marker's cells, border included, one pixel per cell (CV_8UC1, 0 or
  // 255): what cv::aruco::drawMarker gives at its natural size. Shared
  // between frames, not copied.
  cv::Mat pattern;
  // Which of the diver's hands holds it: a pair card (a whole token) is
  // held in both, in front of the chest; a one-hand card in that hand.
  enum class Hold { kBoth, kLeft, kRight } hold = Hold::kBoth;
  // Between tokens the card is turned away: its blank back, edge-on.
  bool turned_away = false;
  float turn = 0;  // Extra yaw of a turned-away card, radians.
};

struct Diver {
  int id = 0;
  Eigen::Vector3f hip = Eigen::Vector3f(0, 4, -1.5f);  // Hip centre, world.
  float heading = 0;  // Direction the head points, yaw from +y (radians).
  float pitch = 0;    // 0: prone, swimming; pi/2: upright.
  float kick_hz = 1.5f;
  float kick_phase = 0;          // Radians; advances 2 pi kick_hz per second.
  float kick_amplitude = 0.35f;  // Thigh swing, radians.
  DiverLook look;
  // Hands shown to the camera (upright divers); nullopt: arms relaxed.
  std::optional<fsm::Gesture> left_gesture;
  std::optional<fsm::Gesture> right_gesture;
  float hand_roll = 0;      // Jitter of both hands' in-plane rotation.
  float hand_yaw = 0;       // Out-of-plane turn of the hands.
  bool transition = false;  // The hands are between two gestures.
  // Card mode: the cards the hands hold up (they then show no gesture);
  // empty with card_mode set: between tokens, arms relaxed.
  bool card_mode = false;
  std::vector<HeldCard> cards;
  float card_size_m = 0.14f;    // The white board's side.
  float marker_size_m = 0.10f;  // The marker's black square.
};

struct Robot {
  int id = 0;
  Eigen::Vector3f centre = Eigen::Vector3f(1, 5, -1.5f);
  float heading = 0;
  float fin_phase = 0;
  cv::Vec3f colour{0.1f, 0.75f, 0.85f};  // Aqua yellow.
};

struct Fish {
  Eigen::Vector3f centre = Eigen::Vector3f(0, 3, -1);
  float heading = 0;
  float length_m = 0.25f;
  float tail_phase = 0;
  cv::Vec3f colour{0.6f, 0.6f, 0.55f};
};

// A distractor for the MDPM tracker: a plate whose brightness flickers
// periodically (at a frequency outside 1-2 Hz) or a drifting dark blob.
struct Flicker {
  Eigen::Vector3f centre = Eigen::Vector3f(-1, 4, -1);
  float size_m = 0.3f;
  float frequency_hz = 4.0f;  // 0: no flicker (a non-periodic blob).
  float phase = 0;
  cv::Vec3f colour{0.05f, 0.05f, 0.05f};
};

struct WorldState {
  double time_s = 0;
  CameraPose camera;
  std::vector<Diver> divers;
  std::vector<Robot> robots;
  std::vector<Fish> fish;
  std::vector<Flicker> flickers;
};

}  // namespace diverlink::sim

#endif  // DIVERLINK_SIM_WORLD_H_
