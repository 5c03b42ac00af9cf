// SPDX-License-Identifier: Apache-2.0

#include "sim/actors.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

#include "opencv2/imgproc.hpp"
#include "sim/hand.h"

namespace diverlink::sim {
namespace {

using Eigen::Vector3f;

enum class Owner : uint8_t {
  kDiver,
  kFlippers,
  kHand,
  kRobot,
  kFish,
  kFlicker
};

// What a label stands for.
struct LabelInfo {
  Owner owner;
  int index;  // Into the world's vector of that kind (divers for kHand).
  bool right_hand = false;
  fsm::Gesture gesture = fsm::Gesture::kZero;
};

struct Primitive {
  enum class Kind { kCapsule, kQuad, kHand } kind;
  std::array<Vector3f, 4> p;  // Capsule: p[0], p[1]; quad: all; hand: p[0].
  float r0 = 0, r1 = 0;       // Capsule radii; hand: palm width (m).
  cv::Vec3f albedo;
  uint8_t label = 0;
  int diver = -1;  // Whose extent it counts in.
  // Hands.
  fsm::Gesture gesture = fsm::Gesture::kZero;
  bool right_hand = false;
  bool glove = false;
  float roll = 0, yaw = 0;
  float depth = 0;  // Distance from the camera, for ordering.
};

// A body frame: forward (head direction), right, up (the back).
struct BodyFrame {
  Vector3f origin, forward, right, up;
  Vector3f At(float f, float r, float u) const {
    return origin + f * forward + r * right + u * up;
  }
};

BodyFrame MakeBodyFrame(const Vector3f& origin, float heading, float pitch) {
  const Vector3f f0(-std::sin(heading), std::cos(heading), 0);
  const Vector3f u0(0, 0, 1);
  BodyFrame b;
  b.origin = origin;
  b.right = f0.cross(u0);
  b.forward = f0 * std::cos(pitch) + u0 * std::sin(pitch);
  b.up = u0 * std::cos(pitch) - f0 * std::sin(pitch);
  return b;
}

class SceneBuilder {
 public:
  explicit SceneBuilder(std::vector<LabelInfo>& labels) : labels_(labels) {}

  uint8_t NewLabel(LabelInfo info) {
    labels_.push_back(info);
    return static_cast<uint8_t>(std::min<size_t>(labels_.size(), 255));
  }

  void Capsule(const Vector3f& a, const Vector3f& b, float ra, float rb,
               const cv::Vec3f& albedo, uint8_t label, int diver) {
    Primitive p{
        Primitive::Kind::kCapsule, {a, b, a, b}, ra, rb, albedo, label, diver};
    out_.push_back(p);
  }
  void Quad(const std::array<Vector3f, 4>& corners, const cv::Vec3f& albedo,
            uint8_t label, int diver) {
    Primitive p{Primitive::Kind::kQuad, corners, 0, 0, albedo, label, diver};
    out_.push_back(p);
  }
  void Hand(const Vector3f& wrist, float palm_width, fsm::Gesture g,
            bool right_hand, const DiverLook& look, float roll, float yaw,
            uint8_t label, int diver) {
    Primitive p{Primitive::Kind::kHand,
                {wrist, wrist, wrist, wrist},
                palm_width,
                0,
                look.gloves ? look.glove : look.skin,
                label,
                diver};
    p.gesture = g;
    p.right_hand = right_hand;
    p.glove = look.gloves;
    p.roll = roll;
    p.yaw = yaw;
    out_.push_back(p);
  }

  std::vector<Primitive>& primitives() { return out_; }

 private:
  std::vector<LabelInfo>& labels_;
  std::vector<Primitive> out_;
};

// A fin: a flat trapezoid from the ankle along `dir`, in the plane of `dir`
// and `side`.
std::array<Vector3f, 4> Fin(const Vector3f& ankle, const Vector3f& dir,
                            const Vector3f& side, float length) {
  return {ankle - 0.08f * side, ankle + 0.08f * side,
          ankle + length * dir + 0.13f * side,
          ankle + length * dir - 0.13f * side};
}

void AddDiver(const Diver& d, int index, double time_s, SceneBuilder& s) {
  const uint8_t body = s.NewLabel({Owner::kDiver, index});
  const uint8_t fins = s.NewLabel({Owner::kFlippers, index});
  const BodyFrame b = MakeBodyFrame(d.hip, d.heading, d.pitch);
  const DiverLook& look = d.look;
  const bool signing =
      d.left_gesture.has_value() || d.right_gesture.has_value();

  // Torso, tank, head.
  s.Capsule(b.At(0, 0, 0), b.At(0.45f, 0, 0), 0.15f, 0.17f, look.suit, body,
            index);
  s.Capsule(b.At(0.1f, 0, 0.15f), b.At(0.5f, 0, 0.15f), 0.09f, 0.09f, look.tank,
            body, index);
  s.Capsule(b.At(0.6f, 0, 0), b.At(0.72f, 0, 0), 0.11f, 0.1f, look.suit, body,
            index);
  // Mask: dark glass on the face side (-up), with a frame.
  s.Capsule(b.At(0.66f, -0.045f, -0.09f), b.At(0.66f, 0.045f, -0.09f), 0.045f,
            0.045f, cv::Vec3f(0.12f, 0.12f, 0.12f), body, index);

  // Arms.
  for (int side : {-1, 1}) {
    const float sx = 0.21f * static_cast<float>(side);
    const Vector3f shoulder = b.At(0.45f, sx, 0);
    const bool right = side > 0;
    const std::optional<fsm::Gesture>& g =
        right ? d.right_gesture : d.left_gesture;
    if (signing && g) {
      // Upper arm down and forward, forearm up: the hand in front of the
      // chest, towards the camera (-up is the belly side).
      const Vector3f elbow = b.At(0.2f, sx * 1.5f, -0.18f);
      const Vector3f wrist = b.At(0.5f, sx * 1.7f, -0.28f);
      s.Capsule(shoulder, elbow, 0.055f, 0.05f, look.suit, body, index);
      s.Capsule(elbow, wrist, 0.05f, 0.04f, look.suit, body, index);
      const uint8_t hand = s.NewLabel({Owner::kHand, index, right, *g});
      s.Hand(b.At(0.53f, sx * 1.7f, -0.3f), 0.09f, *g, right, look, d.hand_roll,
             d.hand_yaw, hand, index);
    } else {
      // Along the body, as divers swim.
      const Vector3f elbow = b.At(0.2f, sx * 1.15f, -0.05f);
      const Vector3f wrist = b.At(-0.05f, sx * 1.1f, -0.05f);
      s.Capsule(shoulder, elbow, 0.055f, 0.05f, look.suit, body, index);
      s.Capsule(elbow, wrist, 0.05f, 0.045f, look.suit, body, index);
      s.Capsule(wrist, b.At(-0.13f, sx * 1.1f, -0.05f), 0.045f, 0.04f,
                look.gloves ? look.glove : look.skin, body, index);
    }
  }

  // Exhaled bubbles rising from the regulator, a new cloud every few
  // seconds. They belong to no actor (label 0): they occlude, and are not
  // part of the diver's box.
  constexpr uint8_t kNoActor = 0;
  for (int i = 0; i < 6; ++i) {
    const float age =
        static_cast<float>(std::fmod(time_s + 0.37 * i + 0.61 * d.id, 4.0));
    if (age > 2.0f) continue;
    const float wobble = 0.04f * std::sin(9.0f * age + static_cast<float>(i));
    const Eigen::Vector3f at =
        b.At(0.72f, wobble, -0.05f) + Eigen::Vector3f(0, 0, 0.55f * age);
    if (at.z() > -0.05f) continue;
    const float r = 0.012f + 0.006f * static_cast<float>(i % 3) + 0.01f * age;
    s.Capsule(at, at + Eigen::Vector3f(0, 0, 0.001f), r, r,
              cv::Vec3f(0.95f, 0.95f, 0.9f), kNoActor, -1);
  }

  // Legs with the flutter kick: thighs swing in opposition, shins and fins
  // lag behind.
  for (int side : {-1, 1}) {
    const float phase =
        d.kick_phase + (side > 0 ? static_cast<float>(M_PI) : 0.0f);
    const float a = d.kick_amplitude;
    const float thigh = a * std::sin(phase);
    const float shin = thigh + 0.5f * a * std::sin(phase - 0.8f);
    const float fin = shin + 0.6f * a * std::sin(phase - 1.6f);
    auto leg_dir = [&b](float angle) {
      return Vector3f(-b.forward * std::cos(angle) + b.up * std::sin(angle));
    };
    const Vector3f hip = b.At(0, 0.1f * static_cast<float>(side), 0);
    const Vector3f knee = hip + 0.42f * leg_dir(thigh);
    const Vector3f ankle = knee + 0.42f * leg_dir(shin);
    s.Capsule(hip, knee, 0.085f, 0.065f, look.suit, body, index);
    s.Capsule(knee, ankle, 0.06f, 0.045f, look.suit, body, index);
    s.Quad(Fin(ankle, leg_dir(fin), b.right, 0.6f), look.fins, fins, index);
  }
}

void AddRobot(const Robot& r, int index, SceneBuilder& s) {
  const uint8_t label = s.NewLabel({Owner::kRobot, index});
  const BodyFrame b = MakeBodyFrame(r.centre, r.heading, 0);
  s.Capsule(b.At(-0.25f, 0, 0), b.At(0.25f, 0, 0), 0.13f, 0.13f, r.colour,
            label, -1);
  s.Capsule(b.At(-0.2f, 0, 0.1f), b.At(0.2f, 0, 0.1f), 0.05f, 0.05f,
            cv::Vec3f(0.1f, 0.1f, 0.1f), label, -1);
  // Six flippers, paddling.
  for (int i = 0; i < 3; ++i) {
    for (int side : {-1, 1}) {
      const float f = -0.22f + 0.22f * static_cast<float>(i);
      const float swing = 0.5f * std::sin(r.fin_phase + static_cast<float>(i));
      const Vector3f root = b.At(f, 0.15f * static_cast<float>(side), 0);
      const Vector3f tip = root + 0.2f * static_cast<float>(side) * b.right +
                           0.1f * swing * b.up;
      s.Quad({root - 0.05f * b.forward, root + 0.05f * b.forward,
              tip + 0.06f * b.forward, tip - 0.06f * b.forward},
             cv::Vec3f(0.08f, 0.08f, 0.08f), label, -1);
    }
  }
}

void AddFish(const Fish& f, int index, SceneBuilder& s) {
  const uint8_t label = s.NewLabel({Owner::kFish, index});
  const BodyFrame b = MakeBodyFrame(f.centre, f.heading, 0);
  const float l = f.length_m;
  s.Capsule(b.At(-0.3f * l, 0, 0), b.At(0.3f * l, 0, 0), 0.14f * l, 0.1f * l,
            f.colour, label, -1);
  const float swing = 0.25f * l * std::sin(f.tail_phase);
  const Vector3f root = b.At(-0.35f * l, 0, 0);
  const Vector3f tip = b.At(-0.6f * l, swing, 0);
  s.Quad({root - 0.02f * l * b.up, root + 0.02f * l * b.up,
          tip + 0.15f * l * b.up, tip - 0.15f * l * b.up},
         f.colour * 0.8f, label, -1);
}

void AddFlicker(const Flicker& f, int index, double time_s,
                const CameraPose& camera, SceneBuilder& s) {
  const uint8_t label = s.NewLabel({Owner::kFlicker, index});
  const float level =
      f.frequency_hz > 0
          ? 0.5f + 0.5f * static_cast<float>(std::sin(
                              2.0 * M_PI * f.frequency_hz * time_s + f.phase))
          : 1.0f;
  // A plate facing the camera.
  const Vector3f right = camera.rotation.col(0) * (0.5f * f.size_m);
  const Vector3f down = camera.rotation.col(1) * (0.5f * f.size_m);
  s.Quad({f.centre - right - down, f.centre + right - down,
          f.centre + right + down, f.centre - right + down},
         f.colour * (0.3f + 0.7f * level) + cv::Vec3f::all(0.5f * level), label,
         -1);
}

// Draws the primitives far to near; records each diver's projected extent.
class Painter {
 public:
  Painter(const Intrinsics& k, const CameraPose& pose, const Water& w,
          cv::Mat& radiance, cv::Mat& labels)
      : k_(k), pose_(pose), w_(w), radiance_(radiance), labels_(labels) {}

  void Draw(const Primitive& p, cv::Rect2f* extent) {
    switch (p.kind) {
      case Primitive::Kind::kCapsule:
        DrawCapsule(p, extent);
        break;
      case Primitive::Kind::kQuad:
        DrawQuad(p, extent);
        break;
      case Primitive::Kind::kHand:
        DrawOneHand(p, extent);
        break;
    }
  }

 private:
  cv::Scalar Seen(const cv::Vec3f& albedo, const Vector3f& where) const {
    const cv::Vec3f c =
        SeenThroughWater(w_, albedo, (where - pose_.position).norm());
    return cv::Scalar(c[0], c[1], c[2]);
  }

  static void Grow(cv::Rect2f* extent, const cv::Rect2f& r) {
    if (!extent) return;
    *extent = extent->area() > 0 ? (*extent | r) : r;
  }

  void Fill(const std::vector<cv::Point>& poly, const cv::Scalar& colour,
            uint8_t label) {
    cv::fillConvexPoly(radiance_, poly, colour, cv::LINE_8);
    cv::fillConvexPoly(labels_, poly, cv::Scalar(label), cv::LINE_8);
  }

  void DrawCapsule(const Primitive& p, cv::Rect2f* extent) {
    float za, zb;
    const auto a = Project(k_, pose_, p.p[0], &za);
    const auto b = Project(k_, pose_, p.p[1], &zb);
    if (!a || !b) return;
    const float ra = std::max(0.7f, k_.fx * p.r0 / za);
    const float rb = std::max(0.7f, k_.fx * p.r1 / zb);
    cv::Point2f axis = *b - *a;
    const float len = std::hypot(axis.x, axis.y);
    const cv::Point2f n = len > 1e-3f ? cv::Point2f(-axis.y / len, axis.x / len)
                                      : cv::Point2f(1, 0);
    const Vector3f mid = 0.5f * (p.p[0] + p.p[1]);
    // Body shading: a darker silhouette and a lit band on the side that
    // faces the surface.
    const auto up_px =
        Project(k_, pose_, mid + Vector3f(0, 0, 0.5f * (p.r0 + p.r1)));
    const auto mid_px = Project(k_, pose_, mid);
    cv::Point2f lit(0, -1);
    if (up_px && mid_px) lit = *up_px - *mid_px;
    const float lit_len = std::hypot(lit.x, lit.y);
    if (lit_len > 1e-3f) lit *= 1.0f / lit_len;
    const float side = lit.dot(n) >= 0 ? 1.0f : -1.0f;
    const float facing = std::abs(lit.dot(n));

    auto shape = [&](float scale, cv::Point2f offset, const cv::Scalar& colour,
                     uint8_t label) {
      const float sa = ra * scale, sb = rb * scale;
      std::vector<cv::Point> quad = {
          cv::Point(*a + offset + n * sa), cv::Point(*b + offset + n * sb),
          cv::Point(*b + offset - n * sb), cv::Point(*a + offset - n * sa)};
      Fill(quad, colour, label);
      cv::circle(radiance_, *a + offset, static_cast<int>(sa), colour,
                 cv::FILLED);
      cv::circle(radiance_, *b + offset, static_cast<int>(sb), colour,
                 cv::FILLED);
      cv::circle(labels_, *a + offset, static_cast<int>(sa), cv::Scalar(label),
                 cv::FILLED);
      cv::circle(labels_, *b + offset, static_cast<int>(sb), cv::Scalar(label),
                 cv::FILLED);
    };
    shape(1.0f, {0, 0}, Seen(p.albedo * 0.65f, mid), p.label);
    const float band = 0.45f * (0.5f + 0.5f * facing);
    shape(0.5f, n * (side * 0.35f * (ra + rb) * 0.5f),
          Seen(p.albedo * (0.8f + band), mid), p.label);
    const float r = std::max(ra, rb);
    Grow(extent, cv::Rect2f(std::min(a->x, b->x) - r, std::min(a->y, b->y) - r,
                            std::abs(a->x - b->x) + 2 * r,
                            std::abs(a->y - b->y) + 2 * r));
  }

  void DrawQuad(const Primitive& p, cv::Rect2f* extent) {
    std::vector<cv::Point> poly;
    std::vector<cv::Point2f> polyf;
    for (const Vector3f& corner : p.p) {
      const auto q = Project(k_, pose_, corner);
      if (!q) return;
      poly.emplace_back(*q);
      polyf.push_back(*q);
    }
    const Vector3f normal =
        (p.p[1] - p.p[0]).cross(p.p[3] - p.p[0]).normalized();
    // Lit from above: a fin turning edge-on to the light darkens.
    const float shade = 0.35f + 0.65f * std::abs(normal.z());
    const Vector3f centre = 0.25f * (p.p[0] + p.p[1] + p.p[2] + p.p[3]);
    Fill(poly, Seen(p.albedo * shade, centre), p.label);
    Grow(extent, cv::boundingRect(polyf));
  }

  void DrawOneHand(const Primitive& p, cv::Rect2f* extent) {
    float depth;
    const auto wrist = Project(k_, pose_, p.p[0], &depth);
    if (!wrist) return;
    HandPose pose;
    pose.wrist = *wrist;
    pose.palm_width = k_.fx * p.r0 / depth;
    pose.roll = p.roll;
    pose.yaw = p.yaw;
    pose.right_hand = p.right_hand;
    HandLook look;
    const cv::Vec3f c =
        SeenThroughWater(w_, p.albedo, (p.p[0] - pose_.position).norm());
    look.colour = c;
    look.glove = p.glove;
    const cv::Rect box =
        DrawHand(p.gesture, pose, look, p.label, radiance_, labels_);
    if (box.area() > 0) Grow(extent, cv::Rect2f(box));
  }

  const Intrinsics& k_;
  const CameraPose& pose_;
  const Water& w_;
  cv::Mat& radiance_;
  cv::Mat& labels_;
};

}  // namespace

void DrawActors(const WorldState& world, const Intrinsics& k,
                const Water& water, cv::Mat& radiance, cv::Mat& labels,
                FrameTruth* truth) {
  std::vector<LabelInfo> info;
  SceneBuilder scene(info);
  for (size_t i = 0; i < world.divers.size(); ++i) {
    AddDiver(world.divers[i], static_cast<int>(i), world.time_s, scene);
  }
  for (size_t i = 0; i < world.robots.size(); ++i) {
    AddRobot(world.robots[i], static_cast<int>(i), scene);
  }
  for (size_t i = 0; i < world.fish.size(); ++i) {
    AddFish(world.fish[i], static_cast<int>(i), scene);
  }
  for (size_t i = 0; i < world.flickers.size(); ++i) {
    AddFlicker(world.flickers[i], static_cast<int>(i), world.time_s,
               world.camera, scene);
  }
  std::vector<Primitive>& prims = scene.primitives();
  for (Primitive& p : prims) {
    const Vector3f centre = 0.25f * (p.p[0] + p.p[1] + p.p[2] + p.p[3]);
    p.depth = (centre - world.camera.position).norm();
  }
  std::stable_sort(
      prims.begin(), prims.end(),
      [](const Primitive& a, const Primitive& b) { return a.depth > b.depth; });
  std::vector<cv::Rect2f> extents(world.divers.size());
  Painter painter(k, world.camera, water, radiance, labels);
  for (const Primitive& p : prims) {
    painter.Draw(p, p.diver >= 0 ? &extents[p.diver] : nullptr);
  }
  if (!truth) return;

  // Boxes and pixel counts per label, in one pass.
  const int n = static_cast<int>(std::min<size_t>(info.size(), 254)) + 1;
  std::vector<int> x0(n, INT32_MAX), y0(n, INT32_MAX), x1(n, -1), y1(n, -1),
      count(n, 0);
  for (int y = 0; y < labels.rows; ++y) {
    const uint8_t* row = labels.ptr<uint8_t>(y);
    for (int x = 0; x < labels.cols; ++x) {
      const int l = row[x];
      if (l == 0 || l >= n) continue;
      ++count[l];
      x0[l] = std::min(x0[l], x);
      x1[l] = std::max(x1[l], x);
      y0[l] = std::min(y0[l], y);
      y1[l] = std::max(y1[l], y);
    }
  }
  auto box_of = [&](int l) {
    return count[l] == 0
               ? cv::Rect()
               : cv::Rect(x0[l], y0[l], x1[l] - x0[l] + 1, y1[l] - y0[l] + 1);
  };
  *truth = FrameTruth();
  truth->divers.resize(world.divers.size());
  const cv::Rect2f image(0, 0, static_cast<float>(k.width),
                         static_cast<float>(k.height));
  for (size_t i = 0; i < world.divers.size(); ++i) {
    const Diver& d = world.divers[i];
    DiverTruth& t = truth->divers[i];
    t.id = d.id;
    t.distance_m = (d.hip - world.camera.position).norm();
    t.transmission = 0;
    for (int c = 0; c < 3; ++c) {
      t.transmission += std::exp(-water.attenuation[c] * t.distance_m) / 3.0f;
    }
    t.kick_hz = d.kick_hz;
    t.kick_phase = std::fmod(d.kick_phase, 2.0f * static_cast<float>(M_PI));
    t.left_gesture = d.left_gesture;
    t.right_gesture = d.right_gesture;
    t.transition = d.transition;
    const cv::Rect2f& e = extents[i];
    t.in_frame_fraction = e.area() > 0 ? (e & image).area() / e.area() : 0.0f;
  }
  for (int l = 1; l < n; ++l) {
    const LabelInfo& li = info[l - 1];
    const cv::Rect box = box_of(l);
    switch (li.owner) {
      case Owner::kDiver:
      case Owner::kFlippers: {
        DiverTruth& t = truth->divers[li.index];
        t.box =
            t.box.area() > 0 ? (box.area() > 0 ? (t.box | box) : t.box) : box;
        t.visible_pixels += count[l];
        if (li.owner == Owner::kFlippers) t.flipper_box = box;
        break;
      }
      case Owner::kHand: {
        DiverTruth& t = truth->divers[li.index];
        if (box.area() > 0) t.box = t.box.area() > 0 ? (t.box | box) : box;
        t.visible_pixels += count[l];
        if (count[l] > 0) {
          truth->hands.push_back({world.divers[li.index].id, li.right_hand,
                                  li.gesture, box, count[l]});
        }
        break;
      }
      case Owner::kRobot:
        truth->robots.push_back({world.robots[li.index].id, box, count[l]});
        break;
      case Owner::kFish:
        truth->fish.push_back({li.index, box, count[l]});
        break;
      case Owner::kFlicker:
        truth->flickers.push_back({li.index, box, count[l]});
        break;
    }
  }
}

}  // namespace diverlink::sim
