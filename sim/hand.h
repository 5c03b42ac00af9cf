// SPDX-License-Identifier: Apache-2.0
//
// Synthetic diver hands: draws one hand showing one of the ten gestures
// (shared/spec/gestures.md) into a float radiance image and a label mask,
// and gives the same hand's outline as polygons (e.g. for a contour bank).
//
// The model: a palm (rounded convex polygon with thenar bulge), a short
// forearm stub, and five fingers, each a chain of three tapered capsules with
// per-gesture joint angles (flexion towards the palm and in-plane bend). It
// is built in 3-D in a hand-local frame (units = palm widths; origin at the
// wrist, +y along the fingers, +x towards the thumb of a right hand seen from
// its palm side, +z out of the palm), then mirrored for handedness and for
// the face shown, turned by yaw, projected orthographically, rotated by roll,
// scaled by palm_width and placed at the wrist. Parts are painted back to
// front with dark outlines, so fingers that overlap stay separable.
//
// Left, right and mirroring (the diver faces the camera):
//   - Seen from the palm, a right hand has its thumb on the image's RIGHT
//     (towards the diver's body midline; the hand itself is on the image's
//     left). Seen from the back, the same right hand has its thumb on the
//     image's left. A left hand is the exact mirror: palm view -> thumb on
//     the image's left, back view -> thumb on the image's right. So the
//     thumb is on the image's right iff right_hand == palm_to_camera.
//   - Consequently the left hand at a pose equals the horizontal mirror of
//     the right hand at the mirrored pose (wrist.x -> width - 1 - wrist.x,
//     roll -> -roll, yaw -> -yaw, same palm_to_camera), for every gesture
//     except kLeft / kRight, which the mirror swaps (kLeft <-> kRight).
//   - kLeft / kRight: a fist held upright with the thumb stuck out sideways.
//     The gesture, not the hand, fixes where the thumb points: for kLeft it
//     points to the IMAGE'S LEFT (the diver's right, the robot's left), for
//     kRight to the image's right, for either hand and with roll = 0. This
//     follows the authors' labelled crops (shared/data/real/hands d6/u6 =
//     left, d7/u7 = right) rather than the literal "diver's left" wording of
//     gestures.md (consistent with the robot moving the way the thumb
//     points; flip kLeftThumbImageDirection in hand.cc, and the test, if
//     the project settles the other way). A hand whose
//     natural thumb side disagrees shows its other face (a right hand makes
//     kLeft with its back to the camera): for these two gestures
//     palm_to_camera is a preference that the gesture may override.
//
// Thread-safety: pure functions without shared state; safe to call
// concurrently (on distinct output images).

#ifndef DIVERLINK_SIM_HAND_H_
#define DIVERLINK_SIM_HAND_H_

#include <cstdint>
#include <vector>

#include "fsm/grammar.h"
#include "opencv2/core.hpp"

namespace diverlink::sim {

struct HandPose {
  cv::Point2f wrist;      // Image position of the wrist, pixels.
  float palm_width = 40;  // Palm width in pixels (sets the scale; fingers ~
                          // 0.9-1.1 palm width long).
  float roll = 0;  // In-plane rotation, radians, 0 = fingers pointing up in
                   // the image; positive turns the fingers towards the
                   // image's right (clockwise on screen).
  float yaw = 0;   // Out-of-plane turn about the hand's long axis, radians
                   // (-1.2..1.2): a 3-D turn, so the palm is foreshortened
                   // horizontally by cos(yaw) and parts in front of it
                   // (curled fingers, the thumb) shift sideways; it also
                   // shifts shading. Positive turns the hand's image-right
                   // edge away from the camera (that side gets darker).
  bool right_hand = false;     // The diver's right hand (appears on the image's
                               // LEFT when the diver faces the camera).
  bool palm_to_camera = true;  // The diver shows the palm (as in the
                               // gestures) or the back of the hand.
};

struct HandLook {
  cv::Vec3f colour;    // BGR in [0,1] as it should appear (the caller has
                       // already applied the water's colour cast and
                       // attenuation).
  bool glove = false;  // Gloves: thicker fingers, no nail/crease detail.
};

// Draws one hand showing `gesture` into `radiance` (CV_32FC3, BGR in [0,1])
// and writes `label` into `mask` (CV_8UC1, same size) on its pixels.
// Anti-aliased edges in radiance; mask is the hard coverage (the pixels the
// hand covers, whatever was there before is overwritten, so later hands
// occlude earlier ones). Radiance changes only on mask pixels and their 1-px
// anti-aliased border. Shading: light from above, yaw-dependent side
// shading, darker outlines and lines between fingers.
// Returns the bounding box of the mask pixels written, clipped to the image;
// an empty rect (and both images untouched) when the hand is fully outside,
// when the images are empty, of the wrong type or of different sizes, or
// when the pose is not finite or palm_width <= 0.
// Takes ~0.2 ms at palm_width 40 px (one core).
cv::Rect DrawHand(fsm::Gesture gesture, const HandPose& pose,
                  const HandLook& look, uint8_t label, cv::Mat& radiance,
                  cv::Mat& mask);

// The hand's outline in image pixels (not clipped to any image): the union
// outline of forearm stub + palm + fingers, same geometry as DrawHand
// without gloves (it is traced from the same coverage rasterised at up to
// 4x, so it agrees with the mask to a fraction of a pixel). Outer boundaries
// come first, then holes (kOk's ring has one). Empty when palm_width <= 0 or
// over ~3000 px, or the pose is not finite.
std::vector<std::vector<cv::Point2f>> HandOutline(fsm::Gesture gesture,
                                                  const HandPose& pose);

}  // namespace diverlink::sim

#endif  // DIVERLINK_SIM_HAND_H_
