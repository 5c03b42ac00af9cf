// SPDX-License-Identifier: Apache-2.0

#include "sim/truth_json.h"

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace diverlink::sim {
namespace {

std::string Box(const cv::Rect& r) {
  if (r.area() == 0) return "null";
  return absl::StrCat("[", r.x, ",", r.y, ",", r.x + r.width, ",",
                      r.y + r.height, "]");
}

}  // namespace

std::string TruthJsonLine(int frame, double time_s, const std::string& image,
                          const FrameTruth& truth) {
  std::string out = absl::StrFormat(
      "{\"frame\":%d,\"time_s\":%.4f,\"image\":\"%s\",\"divers\":[", frame,
      time_s, image);
  for (size_t i = 0; i < truth.divers.size(); ++i) {
    const DiverTruth& d = truth.divers[i];
    absl::StrAppend(
        &out, i ? "," : "", "{\"id\":", d.id, ",\"box\":", Box(d.box),
        ",\"flipper_box\":", Box(d.flipper_box),
        ",\"visible_pixels\":", d.visible_pixels,
        absl::StrFormat(
            ",\"in_frame\":%.3f,\"distance_m\":%.3f,\"transmission\":%.3f,"
            "\"kick_hz\":%.3f,\"kick_phase\":%.3f",
            d.in_frame_fraction, d.distance_m, d.transmission, d.kick_hz,
            d.kick_phase));
    if (d.left_gesture || d.right_gesture) {
      absl::StrAppend(&out, ",\"token\":{\"left\":\"",
                      d.left_gesture ? fsm::GestureName(*d.left_gesture) : "",
                      "\",\"right\":\"",
                      d.right_gesture ? fsm::GestureName(*d.right_gesture) : "",
                      "\"}",
                      ",\"transition\":", d.transition ? "true" : "false");
    }
    out += "}";
  }
  out += "],\"hands\":[";
  for (size_t i = 0; i < truth.hands.size(); ++i) {
    const HandTruth& h = truth.hands[i];
    absl::StrAppend(&out, i ? "," : "", "{\"diver\":", h.diver_id,
                    ",\"side\":\"", h.right_hand ? "right" : "left",
                    "\",\"gesture\":\"", fsm::GestureName(h.gesture),
                    "\",\"box\":", Box(h.box),
                    ",\"visible_pixels\":", h.visible_pixels, "}");
  }
  auto objects = [&out](const char* key, const std::vector<ObjectTruth>& v) {
    absl::StrAppend(&out, "],\"", key, "\":[");
    for (size_t i = 0; i < v.size(); ++i) {
      absl::StrAppend(&out, i ? "," : "", "{\"id\":", v[i].id,
                      ",\"box\":", Box(v[i].box),
                      ",\"visible_pixels\":", v[i].visible_pixels, "}");
    }
  };
  out += "],\"cards\":[";
  for (size_t i = 0; i < truth.cards.size(); ++i) {
    const CardTruth& c = truth.cards[i];
    const char* hold = c.hold == HeldCard::Hold::kBoth   ? "both"
                       : c.hold == HeldCard::Hold::kLeft ? "left"
                                                         : "right";
    absl::StrAppend(&out, i ? "," : "", "{\"diver\":", c.diver_id,
                    ",\"id\":", c.marker_id, ",\"hand\":\"", hold,
                    "\",\"corners\":[");
    for (int k = 0; k < 4; ++k) {
      absl::StrAppend(
          &out, k ? "," : "",
          absl::StrFormat("[%.2f,%.2f]", c.corners[k].x, c.corners[k].y));
    }
    absl::StrAppend(&out, "],\"visible_pixels\":", c.visible_pixels,
                    ",\"visible\":", c.visible ? "true" : "false", "}");
  }
  objects("robots", truth.robots);
  objects("fish", truth.fish);
  objects("flickers", truth.flickers);
  out += "]}";
  return out;
}

}  // namespace diverlink::sim
