// SPDX-License-Identifier: Apache-2.0

#include "tests/water_hands.h"

#include <cstdint>

#include "sim/hand.h"

namespace diverlink::testing {

cv::Mat WaterWithHands(cv::Size size, const std::vector<WaterHand>& hands,
                       float palm_width, std::vector<cv::Rect>* boxes) {
  cv::Mat radiance(size, CV_32FC3, cv::Scalar(0.55, 0.45, 0.12));
  cv::Mat mask(size, CV_8U, cv::Scalar(0));
  for (size_t i = 0; i < hands.size(); ++i) {
    sim::HandPose pose;
    pose.wrist = hands[i].wrist;
    pose.palm_width = palm_width;
    pose.right_hand = hands[i].right_hand;
    sim::HandLook look;
    look.colour = cv::Vec3f(0.30f, 0.40f, 0.42f);  // Skin, red attenuated.
    boxes->push_back(sim::DrawHand(hands[i].gesture, pose, look,
                                   static_cast<uint8_t>(i + 1), radiance,
                                   mask));
  }
  cv::Mat bgr;
  radiance.convertTo(bgr, CV_8UC3, 255);
  return bgr;
}

}  // namespace diverlink::testing
