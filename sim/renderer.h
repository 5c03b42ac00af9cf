// SPDX-License-Identifier: Apache-2.0
//
// Renders a WorldState as the robot's camera sees it under water, with the
// ground truth of every actor: boxes from the pixels actually drawn (so a
// box is exactly what is visible, occlusion and frame edges included).
//
// The background (floor, walls, surface, open water) is ray-cast once per
// camera pose and cached; each frame then only animates caustics, draws the
// actors, particles and sensor effects. A Renderer is not thread-safe; use
// one per thread. The same environment, world state and frame number give
// the same image bit for bit.

#ifndef DIVERLINK_SIM_RENDERER_H_
#define DIVERLINK_SIM_RENDERER_H_

#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <vector>

#include "fsm/grammar.h"
#include "opencv2/core.hpp"
#include "sim/camera.h"
#include "sim/world.h"

namespace diverlink::sim {

struct DiverTruth {
  int id = 0;
  cv::Rect box;          // Whole body as visible (empty: not in view).
  cv::Rect flipper_box;  // Both fins as visible.
  int visible_pixels = 0;
  // Share of the diver's projected extent inside the image (1: all in).
  float in_frame_fraction = 0;
  float distance_m = 0;  // Camera to hip.
  // Share of the diver's own light that reaches the camera through the
  // water (mean over colour channels, 0-1): how visible it is at all. A
  // diver far away in murky water has a box but almost no contrast.
  float transmission = 0;
  float kick_hz = 0;
  float kick_phase = 0;
  // Gesture scenes: the hands shown (diver's own left and right).
  std::optional<fsm::Gesture> left_gesture;
  std::optional<fsm::Gesture> right_gesture;
  bool transition = false;
};

struct HandTruth {
  int diver_id = 0;
  bool right_hand = false;  // The diver's right (the image's left side).
  fsm::Gesture gesture = fsm::Gesture::kZero;
  cv::Rect box;
  int visible_pixels = 0;
};

// A marker card's face as drawn (the card's back shows no marker and has no
// truth).
struct CardTruth {
  int diver_id = 0;
  int marker_id = 0;
  HeldCard::Hold hold = HeldCard::Hold::kBoth;
  // The marker's black square in the image, pixels: its own top-left,
  // top-right, bottom-right, bottom-left (cv::aruco's corner order).
  std::array<cv::Point2f, 4> corners;
  int visible_pixels = 0;  // The card's pixels not occluded or outside.
  // Readable in principle: all four corners in the frame, the square not
  // too small (kMinVisibleMarkerSidePx) and not mostly hidden.
  bool visible = false;
};

// The smallest marker side (pixels) a truth calls visible: about 1.5 px a
// cell for a 36h11 tag (8 cells with its border), what detectors need.
inline constexpr float kMinVisibleMarkerSidePx = 12.0f;

struct ObjectTruth {
  int id = 0;
  cv::Rect box;
  int visible_pixels = 0;
};

struct FrameTruth {
  std::vector<DiverTruth> divers;
  std::vector<HandTruth> hands;
  std::vector<CardTruth> cards;
  std::vector<ObjectTruth> robots;
  std::vector<ObjectTruth> fish;
  std::vector<ObjectTruth> flickers;
};

class Renderer {
 public:
  Renderer(const Intrinsics& intrinsics, const Environment& environment);
  ~Renderer();

  Renderer(const Renderer&) = delete;
  Renderer& operator=(const Renderer&) = delete;

  // Renders `world` into a BGR8 image and fills `truth` (may be null).
  // `frame` seeds the per-frame randomness (particles, noise).
  cv::Mat Render(const WorldState& world, int64_t frame, FrameTruth* truth);

  // Which actor part each pixel of the last rendered frame shows: 0 for
  // none; the truth's boxes and pixel counts are computed from it.
  const cv::Mat& labels() const;

  const Intrinsics& intrinsics() const;
  const Environment& environment() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace diverlink::sim

#endif  // DIVERLINK_SIM_RENDERER_H_
