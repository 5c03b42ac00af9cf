// SPDX-License-Identifier: Apache-2.0
//
// Test frames of hands in water: pool-like water (hue ~100) with hands of
// under-water skin colour drawn by the sim's hand model (sim/hand.h), for
// the tests of the gesture pipelines' parts.

#ifndef DIVERLINK_TESTS_WATER_HANDS_H_
#define DIVERLINK_TESTS_WATER_HANDS_H_

#include <vector>

#include "fsm/grammar.h"
#include "opencv2/core.hpp"

namespace diverlink::testing {

struct WaterHand {
  fsm::Gesture gesture;
  cv::Point2f wrist;
  bool right_hand = false;  // The diver's right hand (sim::HandPose).
};

// A BGR8 frame of `size` showing `hands`, each with a palm `palm_width`
// pixels wide; `boxes` gets each hand's box, in order.
cv::Mat WaterWithHands(cv::Size size, const std::vector<WaterHand>& hands,
                       float palm_width, std::vector<cv::Rect>* boxes);

}  // namespace diverlink::testing

#endif  // DIVERLINK_TESTS_WATER_HANDS_H_
