// SPDX-License-Identifier: Apache-2.0

#include "sim/actors.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <vector>

#include "opencv2/imgproc.hpp"
#include "sim/hand.h"

namespace diverlink::sim {
namespace {

using Eigen::Vector3f;

// Reflectance of a card's white board and of the marker's black ink (matte
// laminated print; neither is perfectly white or black).
constexpr float kCardWhite = 0.85f;
constexpr float kCardBlack = 0.05f;
// Where a signing diver's hands are: this far to the side of the body's
// axis, and a card's centre this far up from the hip.
constexpr float kHandLateral = 0.21f * 1.7f;
constexpr float kCardHeight = 0.56f;

enum class Owner : uint8_t {
  kDiver,
  kFlippers,
  kHand,
  kRobot,
  kFish,
  kFlicker,
  kCard
};

// What a label stands for.
struct LabelInfo {
  Owner owner;
  int index;  // Into the world's vector of that kind (divers for kHand).
  bool right_hand = false;
  fsm::Gesture gesture = fsm::Gesture::kZero;
  int card = -1;  // kCard: into the diver's cards.
};

struct Primitive {
  enum class Kind { kCapsule, kQuad, kHand, kCard } kind;
  // Capsule: p[0], p[1]; quad: all; hand: p[0]; card: the board's corners,
  // its face's top-left, top-right, bottom-right, bottom-left.
  std::array<Vector3f, 4> p;
  float r0 = 0, r1 = 0;  // Capsule radii; hand: palm width (m).
  cv::Vec3f albedo;
  uint8_t label = 0;
  int diver = -1;  // Whose extent it counts in.
  // Hands.
  fsm::Gesture gesture = fsm::Gesture::kZero;
  bool right_hand = false;
  bool glove = false;
  float roll = 0, yaw = 0;
  // Cards: the marker's cells and its share of the board's side.
  cv::Mat pattern = cv::Mat();
  float marker_fraction = 0;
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

  void Card(const std::array<Vector3f, 4>& corners, const cv::Mat& pattern,
            float marker_fraction, uint8_t label, int diver) {
    Primitive p{Primitive::Kind::kCard,     corners, 0,    0,
                cv::Vec3f::all(kCardWhite), label,   diver};
    p.pattern = pattern;
    p.marker_fraction = marker_fraction;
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

// The corners of a card of side `size` centred at `centre` facing along
// `facing` (towards the camera) with `up` its upright edge: top-left,
// top-right, bottom-right, bottom-left as seen from the front. `yaw` turns
// it about its vertical axis, `roll` in its plane.
std::array<Vector3f, 4> CardCorners(const Vector3f& centre,
                                    const Vector3f& facing, const Vector3f& up,
                                    float size, float yaw, float roll) {
  const Eigen::AngleAxisf turn(yaw, up);
  const Vector3f n = turn * facing;
  // Seen from the front, the viewer's right is up x facing.
  Vector3f right = turn * up.cross(facing);
  Vector3f top = up;
  const Eigen::AngleAxisf tilt(roll, n);
  right = tilt * right;
  top = tilt * top;
  const float h = 0.5f * size;
  return {centre - h * right + h * top, centre + h * right + h * top,
          centre + h * right - h * top, centre - h * right - h * top};
}

// Card mode: the boards the diver holds up in front of the chest (a pair
// card in both hands, a one-hand card in each); AddDiver draws the arms
// holding them.
void AddCards(const Diver& d, int index, const BodyFrame& b, SceneBuilder& s) {
  // Towards the camera (the belly side) and up along the body.
  const Vector3f facing = -b.up;
  const Vector3f up = b.forward;
  const float fraction = d.marker_size_m / d.card_size_m;
  for (size_t c = 0; c < d.cards.size(); ++c) {
    const HeldCard& card = d.cards[c];
    const uint8_t label = s.NewLabel(
        {Owner::kCard, index, false, fsm::Gesture::kZero, static_cast<int>(c)});
    const float lateral =
        card.hold == HeldCard::Hold::kBoth
            ? 0.0f
            : kHandLateral * (card.hold == HeldCard::Hold::kRight ? 1 : -1);
    // A little nearer the camera than the fists, so it covers them.
    const Vector3f centre = b.At(kCardHeight, lateral, -0.33f);
    s.Card(CardCorners(centre, facing, up, d.card_size_m,
                       d.hand_yaw + card.turn, d.hand_roll),
           card.pattern, fraction, label, index);
  }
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
  const bool cards = d.card_mode && !d.cards.empty();
  if (cards) AddCards(d, index, b, s);
  for (int side : {-1, 1}) {
    const float sx = 0.21f * static_cast<float>(side);
    const Vector3f shoulder = b.At(0.45f, sx, 0);
    const bool right = side > 0;
    const std::optional<fsm::Gesture>& g =
        right ? d.right_gesture : d.left_gesture;
    if (cards) {
      // A pair card is gripped at its side edges, a one-hand card from
      // below; the fists are skin (or glove) capsules behind the board.
      const bool pair = d.cards[0].hold == HeldCard::Hold::kBoth;
      const float half = 0.5f * d.card_size_m;
      const float grip_x =
          pair ? static_cast<float>(side) * (half + 0.015f) : sx * 1.7f;
      const float grip_f = pair ? kCardHeight - 0.02f : kCardHeight - half;
      const Vector3f elbow = b.At(0.2f, sx * 1.5f, -0.18f);
      const Vector3f wrist = b.At(grip_f - 0.06f, grip_x, -0.28f);
      s.Capsule(shoulder, elbow, 0.055f, 0.05f, look.suit, body, index);
      s.Capsule(elbow, wrist, 0.05f, 0.04f, look.suit, body, index);
      s.Capsule(wrist, b.At(grip_f + 0.02f, grip_x, -0.31f), 0.035f, 0.03f,
                look.gloves ? look.glove : look.skin, body, index);
    } else if (signing && g) {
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

// Whether a card face with its marker at `corners` (pixels) and `pixels`
// of its board visible could be read: the whole square in the frame, its
// sides at least kMinVisibleMarkerSidePx, and at least 60 % of the board's
// projected area unoccluded (the board is `board_ratio` squared times the
// square's area).
bool CardReadable(const std::array<cv::Point2f, 4>& corners, int pixels,
                  float board_ratio, const Intrinsics& k) {
  for (const cv::Point2f& c : corners) {
    if (c.x < 0 || c.y < 0 || c.x > static_cast<float>(k.width - 1) ||
        c.y > static_cast<float>(k.height - 1)) {
      return false;
    }
  }
  float side = 0, area = 0;
  for (int i = 0; i < 4; ++i) {
    const cv::Point2f& a = corners[i];
    const cv::Point2f& b = corners[(i + 1) % 4];
    side = side == 0 ? static_cast<float>(cv::norm(b - a))
                     : std::min(side, static_cast<float>(cv::norm(b - a)));
    area += a.x * b.y - b.x * a.y;
  }
  const float board_area = 0.5f * std::abs(area) * board_ratio * board_ratio;
  return side >= kMinVisibleMarkerSidePx &&
         static_cast<float>(pixels) >= 0.6f * board_area;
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
      case Primitive::Kind::kCard:
        DrawCard(p, extent);
        break;
    }
  }

  // The marker squares of the card faces drawn so far, by label (OpenCV
  // pixel coordinates); a card seen from its back has none.
  const std::map<uint8_t, std::array<cv::Point2f, 4>>& card_faces() const {
    return card_faces_;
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

  // A card: its board warped into the frame by the homography of its four
  // projected corners, from a texture of about two texels a pixel so that
  // bilinear sampling anti-aliases the marker's cells as a lens would.
  void DrawCard(const Primitive& p, cv::Rect2f* extent) {
    // OpenCV's pixel coordinates have pixel centres on integers; Project's
    // have them at +0.5 (the renderer's rays go through x + 0.5).
    std::array<cv::Point2f, 4> dst;
    for (int i = 0; i < 4; ++i) {
      const auto q = Project(k_, pose_, p.p[i]);
      if (!q) return;
      dst[i] = *q - cv::Point2f(0.5f, 0.5f);
    }
    const Vector3f centre = 0.25f * (p.p[0] + p.p[1] + p.p[2] + p.p[3]);
    // The face's normal (corners run clockwise seen from the front).
    const Vector3f normal =
        (p.p[3] - p.p[0]).cross(p.p[1] - p.p[0]).normalized();
    const bool face = normal.dot(pose_.position - centre) > 0;
    const cv::Rect roi =
        cv::boundingRect(std::vector<cv::Point2f>(dst.begin(), dst.end())) &
        cv::Rect(0, 0, radiance_.cols, radiance_.rows);
    if (roi.area() == 0) return;
    float side_px = 0;
    for (int i = 0; i < 4; ++i) {
      side_px = std::max(
          side_px, static_cast<float>(cv::norm(dst[i] - dst[(i + 1) % 4])));
    }
    const int cells = std::max(1, p.pattern.cols);
    const int texel_per_cell = std::clamp(
        static_cast<int>(std::ceil(2.0f * side_px * p.marker_fraction /
                                   static_cast<float>(cells))),
        2, 32);
    const int marker_px = cells * texel_per_cell;
    const int board_px = std::max(
        marker_px,
        static_cast<int>(std::lround(static_cast<float>(marker_px) /
                                     std::max(p.marker_fraction, 1e-3f))));
    // Reflectance 0-1 of the board, white, with the marker on its face.
    cv::Mat texture(board_px, board_px, CV_32FC1, cv::Scalar(1));
    const int offset = (board_px - marker_px) / 2;
    if (face && !p.pattern.empty()) {
      cv::Mat cells_f;
      p.pattern.convertTo(cells_f, CV_32F, 1.0 / 255);
      cv::resize(cells_f,
                 texture(cv::Rect(offset, offset, marker_px, marker_px)),
                 cv::Size(marker_px, marker_px), 0, 0, cv::INTER_NEAREST);
    }
    const float edge = static_cast<float>(board_px) - 0.5f;
    const std::array<cv::Point2f, 4> src = {
        cv::Point2f(-0.5f, -0.5f), cv::Point2f(edge, -0.5f),
        cv::Point2f(edge, edge), cv::Point2f(-0.5f, edge)};
    cv::Mat h = cv::getPerspectiveTransform(src.data(), dst.data());
    const cv::Mat shift =
        (cv::Mat_<double>(3, 3) << 1, 0, -roi.x, 0, 1, -roi.y, 0, 0, 1);
    h = shift * h;
    cv::Mat reflect, cover;
    cv::warpPerspective(texture, reflect, h, roi.size(), cv::INTER_LINEAR,
                        cv::BORDER_CONSTANT, cv::Scalar(0));
    cv::warpPerspective(cv::Mat(board_px, board_px, CV_32FC1, cv::Scalar(1)),
                        cover, h, roi.size(), cv::INTER_LINEAR,
                        cv::BORDER_CONSTANT, cv::Scalar(0));
    // Seen through the water at the card's distance; a vertical board gets
    // less of the light from above than one facing up, its back (unlit
    // side) less still.
    const float shade = face ? 0.8f : 0.6f;
    const float range = (centre - pose_.position).norm();
    const cv::Vec3f white = SeenThroughWater(w_, p.albedo * shade, range);
    const cv::Vec3f black =
        SeenThroughWater(w_, cv::Vec3f::all(kCardBlack * shade), range);
    for (int y = 0; y < roi.height; ++y) {
      const float* r_row = reflect.ptr<float>(y);
      const float* c_row = cover.ptr<float>(y);
      auto* out = radiance_.ptr<cv::Vec3f>(roi.y + y) + roi.x;
      uint8_t* lab = labels_.ptr<uint8_t>(roi.y + y) + roi.x;
      for (int x = 0; x < roi.width; ++x) {
        const float a = c_row[x];
        if (a <= 0) continue;
        // Reflectance relative to the coverage: edge texels are part board,
        // part nothing.
        const float t = std::clamp(r_row[x] / a, 0.0f, 1.0f);
        const cv::Vec3f colour = black + t * (white - black);
        out[x] = a * colour + (1 - a) * out[x];
        if (a >= 0.5f) lab[x] = p.label;
      }
    }
    Grow(extent, cv::Rect2f(roi));
    if (!face) return;
    // The marker's square: the middle `marker_fraction` of the board.
    std::array<cv::Point2f, 4> marker;
    const float lo = static_cast<float>(offset) - 0.5f;
    const float hi = static_cast<float>(offset + marker_px) - 0.5f;
    const std::array<cv::Point2f, 4> square = {
        cv::Point2f(lo, lo), cv::Point2f(hi, lo), cv::Point2f(hi, hi),
        cv::Point2f(lo, hi)};
    std::vector<cv::Point2f> mapped;
    cv::perspectiveTransform(
        std::vector<cv::Point2f>(square.begin(), square.end()), mapped,
        shift.inv() * h);
    for (int i = 0; i < 4; ++i) marker[i] = mapped[i];
    card_faces_[p.label] = marker;
  }

  const Intrinsics& k_;
  const CameraPose& pose_;
  const Water& w_;
  cv::Mat& radiance_;
  cv::Mat& labels_;
  std::map<uint8_t, std::array<cv::Point2f, 4>> card_faces_;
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
      case Owner::kCard: {
        DiverTruth& t = truth->divers[li.index];
        if (box.area() > 0) t.box = t.box.area() > 0 ? (t.box | box) : box;
        t.visible_pixels += count[l];
        const auto face = painter.card_faces().find(static_cast<uint8_t>(l));
        if (face == painter.card_faces().end()) break;  // Its back: no marker.
        const Diver& d = world.divers[li.index];
        CardTruth c;
        c.diver_id = d.id;
        c.marker_id = d.cards[li.card].marker_id;
        c.hold = d.cards[li.card].hold;
        c.corners = face->second;
        c.visible_pixels = count[l];
        c.visible = CardReadable(c.corners, count[l],
                                 d.card_size_m / d.marker_size_m, k);
        truth->cards.push_back(c);
        break;
      }
    }
  }
}

}  // namespace diverlink::sim
