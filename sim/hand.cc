// SPDX-License-Identifier: Apache-2.0
#include "sim/hand.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <vector>

#include "opencv2/imgproc.hpp"

namespace diverlink::sim {
namespace {

using fsm::Gesture;

// Fixed-point bits for OpenCV's drawing functions (1/16 px).
constexpr int kShift = 4;
constexpr float kFix = 1 << kShift;

// Tone of the shading layer: 8-bit (OpenCV anti-aliases 8-bit images only);
// kToneBase is the look's colour, lower is darker.
constexpr int kToneBase = 200;
constexpr int kToneOutline = 118;
constexpr int kToneCrease = 168;
constexpr int kToneNail = 224;

// Where kLeft's thumb points in the image: -1 = the image's left (the
// authors' labelled crops); kRight points the other way. See hand.h.
constexpr float kLeftThumbImageDirection = -1;

struct V3 {
  float x, y, z;
};
struct P2 {
  float x, y;
};

enum Finger { kThumb = 0, kIndex, kMiddle, kRing, kPinky, kFingerCount };

// The hand's build in the hand-local frame (palm widths): the base joint of
// each finger (thumb: CMC, inside the thenar), its three segment lengths and
// the radii at the base, the two inner joints and the tip.
struct FingerBuild {
  V3 base;
  std::array<float, 3> length;
  std::array<float, 4> radius;
};
constexpr std::array<FingerBuild, kFingerCount> kBuild = {{
    {{0.27f, 0.16f, 0.04f},
     {0.40f, 0.31f, 0.27f},
     {0.16f, 0.12f, 0.11f, 0.095f}},
    {{0.34f, 0.95f, 0.f}, {0.44f, 0.26f, 0.21f}, {0.115f, 0.11f, 0.1f, 0.092f}},
    {{0.11f, 0.99f, 0.f},
     {0.49f, 0.30f, 0.22f},
     {0.12f, 0.115f, 0.105f, 0.095f}},
    {{-0.12f, 0.96f, 0.f},
     {0.45f, 0.28f, 0.21f},
     {0.11f, 0.105f, 0.097f, 0.09f}},
    {{-0.33f, 0.89f, 0.f},
     {0.35f, 0.21f, 0.19f},
     {0.1f, 0.094f, 0.086f, 0.08f}},
}};

// Joint angles of one finger, radians. spread: in-plane angle of the first
// segment from +y, positive towards the thumb side (+x); bend: further
// in-plane turn at each joint (same sign); flex: flexion at each joint
// towards the palm side (+z). Angles accumulate along the chain.
struct Joints {
  float spread = 0;
  std::array<float, 3> flex = {0, 0, 0};
  std::array<float, 3> bend = {0, 0, 0};
};

struct GestureSpec {
  std::array<Joints, kFingerCount> joints;
  float thumb_depth_bias = 0;  // Thumb across: sorts it nearer the palm side
                               // than the curled fingers it lies on.
  bool thumb_out = false;      // kLeft/kRight: the thumb's side is fixed.
};

constexpr Joints Straight(float spread) {
  return Joints{spread, {0.04f, 0.07f, 0.04f}, {0, 0, 0}};
}
constexpr Joints Curled(float spread) {
  return Joints{spread, {1.45f, 1.65f, 1.1f}, {0, 0, 0}};
}
// The thumb folded across the palm (or across curled fingers); `reach`
// turns it further across (towards the pinky).
constexpr Joints ThumbAcross(float reach) {
  return Joints{0.25f,
                {0.25f, 0.3f * (1 - reach), 0.1f * (1 - reach)},
                {0.f, -1.25f - 0.2f * reach, -0.4f + 0.05f * reach}};
}
constexpr Joints ThumbOut() {
  return Joints{1.0f, {0.12f, 0.f, 0.f}, {0.f, 0.45f, 0.12f}};
}

GestureSpec Spec(Gesture g) {
  GestureSpec s;
  auto& j = s.joints;
  switch (g) {
    case Gesture::kZero:
      j = {ThumbAcross(0.f), Curled(0.04f), Curled(0.f), Curled(-0.03f),
           Curled(-0.06f)};
      s.thumb_depth_bias = 0.5f;
      break;
    case Gesture::kOne:
      j = {ThumbAcross(0.f), Straight(0.02f), Curled(0.f), Curled(-0.03f),
           Curled(-0.06f)};
      s.thumb_depth_bias = 0.5f;
      break;
    case Gesture::kTwo:
      j = {ThumbAcross(0.5f), Straight(0.2f), Straight(-0.12f), Curled(-0.03f),
           Curled(-0.06f)};
      s.thumb_depth_bias = 0.5f;
      break;
    case Gesture::kThree:
      j = {ThumbAcross(1.f), Straight(0.2f), Straight(0.f), Straight(-0.2f),
           Curled(-0.06f)};
      s.thumb_depth_bias = 0.5f;
      break;
    case Gesture::kFour:
      j = {ThumbAcross(0.f), Straight(0.15f), Straight(0.03f), Straight(-0.09f),
           Straight(-0.22f)};
      s.thumb_depth_bias = 0.5f;
      break;
    case Gesture::kFive:
      j = {Joints{0.85f, {0.1f, 0.f, 0.f}, {0.f, 0.15f, 0.1f}}, Straight(0.2f),
           Straight(0.04f), Straight(-0.12f), Straight(-0.3f)};
      break;
    case Gesture::kLeft:
    case Gesture::kRight:
      j = {ThumbOut(), Curled(0.04f), Curled(0.f), Curled(-0.03f),
           Curled(-0.06f)};
      s.thumb_out = true;
      break;
    case Gesture::kPic:
      j = {Joints{1.05f, {0.1f, 0.f, 0.f}, {0.f, 0.4f, 0.1f}}, Straight(0.f),
           Curled(0.f), Curled(-0.03f), Curled(-0.06f)};
      break;
    case Gesture::kOk:
      // Thumb and index curl towards each other in the palm's plane and
      // meet, closing a ring; the other three stand up, spread.
      j = {Joints{0.85f, {0.05f, 0.f, 0.f}, {0.f, 0.f, -0.2f}},
           Joints{0.75f, {0.f, 0.f, 0.f}, {0.f, 1.2f, 0.8f}}, Straight(0.05f),
           Straight(-0.1f), Straight(-0.27f)};
      break;
  }
  return s;
}

// Palm outline (right hand, palm side; wrist at the origin), a convex
// polygon smoothed below. The thumb side bulges (thenar).
constexpr std::array<P2, 14> kPalm = {{
    {-0.37f, 0.02f},
    {0.37f, 0.02f},
    {0.47f, 0.13f},
    {0.54f, 0.32f},
    {0.55f, 0.56f},
    {0.51f, 0.84f},
    {0.44f, 0.98f},
    {0.28f, 1.04f},
    {0.1f, 1.07f},
    {-0.12f, 1.04f},
    {-0.34f, 0.96f},
    {-0.46f, 0.85f},
    {-0.51f, 0.6f},
    {-0.47f, 0.15f},
}};
// Forearm stub below the wrist.
constexpr std::array<P2, 4> kForearm = {
    {{-0.36f, 0.1f}, {0.36f, 0.1f}, {0.39f, -0.3f}, {-0.39f, -0.3f}}};

// Palm creases (palm side): heart and head line, as polylines (the thumb's
// outline draws the life line).
constexpr std::array<std::array<P2, 3>, 2> kCreases = {{
    {{{-0.47f, 0.76f}, {-0.1f, 0.8f}, {0.24f, 0.9f}}},
    {{{0.44f, 0.74f}, {0.05f, 0.66f}, {-0.36f, 0.5f}}},
}};

// Closed curve -> smoother closed curve (Chaikin's corner cutting).
std::vector<cv::Point2f> Smooth(std::vector<cv::Point2f> p, int iterations) {
  for (int it = 0; it < iterations; ++it) {
    std::vector<cv::Point2f> q;
    q.reserve(2 * p.size());
    for (size_t i = 0; i < p.size(); ++i) {
      const cv::Point2f a = p[i], b = p[(i + 1) % p.size()];
      q.push_back(0.75f * a + 0.25f * b);
      q.push_back(0.25f * a + 0.75f * b);
    }
    p = std::move(q);
  }
  return p;
}

// From the hand-local frame to the image.
struct Projector {
  float mirror;  // +1: the canonical (thumb +x) hand; -1: mirrored.
  float view;    // +1: the palm faces the camera; -1: the back does.
  float cos_yaw, sin_yaw, cos_roll, sin_roll, scale;
  cv::Point2f wrist;

  float ViewX(const V3& p) const {
    return mirror * p.x * cos_yaw + view * p.z * sin_yaw;
  }
  // Distance towards the camera, palm widths.
  float Depth(const V3& p) const {
    return -mirror * p.x * sin_yaw + view * p.z * cos_yaw;
  }
  cv::Point2f Image(const V3& p) const {
    const float x = ViewX(p);
    return wrist + scale * cv::Point2f(x * cos_roll + p.y * sin_roll,
                                       x * sin_roll - p.y * cos_roll);
  }
};

struct Capsule {
  cv::Point2f a, b;  // Image px.
  float ra, rb;      // Image px.
};

// One paintable part.
struct Part {
  int layer = 0;    // Paint order: forearm, behind palm, palm, in front.
  float depth = 0;  // Within a layer, far (low) to near.
  int tone = kToneBase;
  std::vector<cv::Point2f> polygon;  // Forearm / palm (convex), or empty.
  std::vector<Capsule> chain;        // A finger, or empty.
  std::vector<std::vector<cv::Point2f>> creases;
  std::vector<cv::RotatedRect> nails;
};

struct HandGeometry {
  std::vector<Part> parts;  // In paint order.
  cv::Rect2f extent;        // Of all coverage, image px.
};

bool Finite(const HandPose& p) {
  return std::isfinite(p.wrist.x) && std::isfinite(p.wrist.y) &&
         std::isfinite(p.palm_width) && std::isfinite(p.roll) &&
         std::isfinite(p.yaw);
}

HandGeometry BuildHand(Gesture gesture, const HandPose& pose, bool glove) {
  const GestureSpec spec = Spec(gesture);
  bool palm_view = pose.palm_to_camera;
  // Thumb on the image's right (unrolled) iff right_hand == palm view.
  float mirror = pose.right_hand == palm_view ? 1.f : -1.f;
  if (spec.thumb_out) {
    const float want = gesture == Gesture::kLeft ? kLeftThumbImageDirection
                                                 : -kLeftThumbImageDirection;
    if (mirror != want) {  // Show the other face.
      palm_view = !palm_view;
      mirror = want;
    }
  }
  const float yaw = std::clamp(pose.yaw, -1.5f, 1.5f);
  const Projector pr{mirror,
                     palm_view ? 1.f : -1.f,
                     std::cos(yaw),
                     std::sin(yaw),
                     std::cos(pose.roll),
                     std::sin(pose.roll),
                     pose.palm_width,
                     pose.wrist};
  const float s = pose.palm_width;
  const float thick = glove ? 1.22f : 1.f;

  HandGeometry g;
  auto flat = [&](const auto& pts, float inflate) {
    std::vector<cv::Point2f> out;
    for (const P2& p : pts) {
      out.push_back(pr.Image({p.x * inflate, p.y, 0.f}));
    }
    return out;
  };

  Part forearm;
  forearm.layer = 0;
  forearm.tone = kToneBase - 14;
  forearm.polygon = flat(kForearm, glove ? 1.04f : 1.f);
  g.parts.push_back(std::move(forearm));

  Part palm;
  palm.layer = 2;
  palm.polygon = Smooth(flat(kPalm, glove ? 1.04f : 1.f), 2);
  if (palm_view && !glove) {
    for (const auto& c : kCreases) palm.creases.push_back(flat(c, 1.f));
  }
  if (!palm_view) {
    // The back of a fist: lines between the curled fingers' knuckles.
    for (int f = kIndex; f < kPinky; ++f) {
      if (spec.joints[f].flex[0] < 1 || spec.joints[f + 1].flex[0] < 1) {
        continue;
      }
      const V3& a = kBuild[f].base;
      const V3& c = kBuild[f + 1].base;
      const float x = 0.5f * (a.x + c.x), y = 0.5f * (a.y + c.y);
      palm.creases.push_back(
          {pr.Image({x, y + 0.1f, 0}), pr.Image({x, y - 0.08f, 0})});
    }
  }
  g.parts.push_back(std::move(palm));

  for (int f = 0; f < kFingerCount; ++f) {
    const FingerBuild& b = kBuild[f];
    const Joints& j = spec.joints[f];
    Part part;
    V3 p = b.base;
    float alpha = j.spread, phi = 0, z_sum = 0, d_sum = 0;
    for (int k = 0; k < 3; ++k) {
      alpha += j.bend[k];
      phi += j.flex[k];
      const float c = std::cos(phi);
      const V3 d{std::sin(alpha) * c, std::cos(alpha) * c, std::sin(phi)};
      const V3 q{p.x + b.length[k] * d.x, p.y + b.length[k] * d.y,
                 p.z + b.length[k] * d.z};
      const Capsule capsule{pr.Image(p), pr.Image(q), s * thick * b.radius[k],
                            s * thick * b.radius[k + 1]};
      // The thumb's metacarpal is also the palm's thenar bulge.
      if (f == kThumb && k == 0) g.parts[1].chain.push_back(capsule);
      part.chain.push_back(capsule);
      z_sum += 0.5f * (p.z + q.z);
      d_sum += 0.5f * (pr.Depth(p) + pr.Depth(q));
      p = q;
    }
    const float side = (palm_view ? 1.f : -1.f) * z_sum / 3;  // >0: front.
    part.layer = side < -0.08f ? 1 : 3;
    // Nearer parts a little brighter.
    part.tone =
        std::clamp(kToneBase + static_cast<int>(std::lround(30 * d_sum / 3)),
                   kToneBase - 25, kToneBase + 25);
    // The bias is towards the palm side (+z), whichever face we see.
    part.depth =
        d_sum / 3 +
        (f == kThumb ? (palm_view ? 1.f : -1.f) * spec.thumb_depth_bias : 0.f);
    // Nails: on the back view of a finger whose last segment faces us.
    if (!palm_view && !glove && f != kThumb && phi < 0.6f) {
      const Capsule& last = part.chain.back();
      const cv::Point2f dir = last.b - last.a;
      const float len = std::hypot(dir.x, dir.y);
      if (len > 1e-3f) {
        const cv::Point2f u = dir / len;
        const float r = last.rb;
        part.nails.emplace_back(
            last.b - 0.55f * r * u, cv::Size2f(1.05f * r, 1.4f * r),
            std::atan2(u.y, u.x) * 180.f / static_cast<float>(CV_PI) + 90.f);
      }
    }
    g.parts.push_back(std::move(part));
  }
  std::stable_sort(g.parts.begin(), g.parts.end(),
                   [](const Part& a, const Part& b) {
                     if (a.layer != b.layer) return a.layer < b.layer;
                     return a.depth < b.depth;
                   });

  float x0 = 1e30f, y0 = 1e30f, x1 = -1e30f, y1 = -1e30f;
  auto grow = [&](cv::Point2f p, float r) {
    x0 = std::min(x0, p.x - r);
    y0 = std::min(y0, p.y - r);
    x1 = std::max(x1, p.x + r);
    y1 = std::max(y1, p.y + r);
  };
  for (const Part& part : g.parts) {
    for (const auto& p : part.polygon) grow(p, 0);
    for (const auto& c : part.chain) {
      grow(c.a, c.ra);
      grow(c.b, c.rb);
    }
  }
  g.extent = cv::Rect2f(x0, y0, x1 - x0, y1 - y0);
  return g;
}

// A smooth convex polygon grown outwards by `d` px (shrunk when d < 0).
std::vector<cv::Point2f> Offset(const std::vector<cv::Point2f>& poly, float d) {
  const size_t n = poly.size();
  const float orientation = cv::contourArea(poly, true) > 0 ? 1.f : -1.f;
  std::vector<cv::Point2f> normal(n);  // Outward normal of edge i -> i + 1.
  for (size_t i = 0; i < n; ++i) {
    const cv::Point2f e = poly[(i + 1) % n] - poly[i];
    const float len = std::max(std::hypot(e.x, e.y), 1e-6f);
    normal[i] = orientation * cv::Point2f(e.y, -e.x) / len;
  }
  std::vector<cv::Point2f> out(n);
  for (size_t i = 0; i < n; ++i) {
    const cv::Point2f a = normal[(i + n - 1) % n], b = normal[i];
    cv::Point2f m = a + b;
    const float len = std::hypot(m.x, m.y);
    m = len > 1e-6f ? m / len : b;
    const float cos_half = std::max(m.dot(b), 0.3f);
    out[i] = poly[i] + (d / cos_half) * m;
  }
  return out;
}

// Drawing into a patch whose pixel (0, 0) is image pixel `origin`.
class PatchPainter {
 public:
  explicit PatchPainter(cv::Point origin) : origin_(origin) {}

  cv::Point Fix(cv::Point2f p) const {
    return {static_cast<int>(std::lround((p.x - origin_.x) * kFix)),
            static_cast<int>(std::lround((p.y - origin_.y) * kFix))};
  }

  std::vector<cv::Point> Fix(const std::vector<cv::Point2f>& poly) const {
    std::vector<cv::Point> out;
    out.reserve(poly.size());
    for (const auto& p : poly) out.push_back(Fix(p));
    return out;
  }

  // The convex hull of the capsule's two end discs, grown by `grow` px.
  std::vector<cv::Point> CapsulePolygon(const Capsule& c, float grow) const {
    const float ra = std::max(c.ra + grow, 0.3f);
    const float rb = std::max(c.rb + grow, 0.3f);
    const int n = std::clamp(static_cast<int>(std::max(ra, rb) * 2.f), 8, 28);
    std::vector<cv::Point> pts;
    pts.reserve(2 * n);
    for (int i = 0; i < n; ++i) {
      const float t = 2.f * static_cast<float>(CV_PI) * static_cast<float>(i) /
                      static_cast<float>(n);
      const cv::Point2f u(std::cos(t), std::sin(t));
      pts.push_back(Fix(c.a + ra * u));
      pts.push_back(Fix(c.b + rb * u));
    }
    std::vector<cv::Point> hull;
    cv::convexHull(pts, hull);
    return hull;
  }

  void FillConvex(cv::Mat& img, const std::vector<cv::Point>& poly, int value,
                  int line_type) const {
    cv::fillConvexPoly(img, poly.data(), static_cast<int>(poly.size()),
                       cv::Scalar(value), line_type, kShift);
  }

  // The hand's coverage (union of all parts) into `img`.
  void Coverage(const HandGeometry& g, cv::Mat& img, int line_type) const {
    for (const Part& part : g.parts) {
      if (!part.polygon.empty()) {
        FillConvex(img, Fix(part.polygon), 255, line_type);
      }
      for (const Capsule& c : part.chain) {
        FillConvex(img, CapsulePolygon(c, 0), 255, line_type);
      }
    }
  }

  // The shading layer: parts painted back to front, each with a dark
  // outline around its union, so that overlapping fingers stay separable.
  void Tone(const HandGeometry& g, float outline_px, cv::Mat& img) const {
    const float half = 0.5f * outline_px;
    for (const Part& part : g.parts) {
      if (!part.polygon.empty()) {
        FillConvex(img, Fix(Offset(part.polygon, half)), kToneOutline,
                   cv::LINE_AA);
      }
      for (const Capsule& c : part.chain) {
        FillConvex(img, CapsulePolygon(c, half), kToneOutline, cv::LINE_AA);
      }
      if (!part.polygon.empty()) {
        FillConvex(img, Fix(Offset(part.polygon, -half)), part.tone,
                   cv::LINE_AA);
      }
      for (const Capsule& c : part.chain) {
        FillConvex(img, CapsulePolygon(c, -half), part.tone, cv::LINE_AA);
      }
      for (const auto& crease : part.creases) {
        cv::polylines(img, Fix(crease), false, cv::Scalar(kToneCrease), 1,
                      cv::LINE_AA, kShift);
      }
      for (const cv::RotatedRect& nail : part.nails) {
        cv::ellipse(img, Fix(nail.center),
                    cv::Size(static_cast<int>(nail.size.width * kFix / 2),
                             static_cast<int>(nail.size.height * kFix / 2)),
                    nail.angle, 0, 360, cv::Scalar(kToneNail), -1, cv::LINE_AA,
                    kShift);
      }
    }
  }

 private:
  cv::Point origin_;
};

// Fills the holes of `hard` smaller than `max_area` px (pinholes where
// touching parts meet; kOk's ring is far bigger), also in `soft` if given.
void FillPinholes(cv::Mat& hard, cv::Mat* soft, double max_area) {
  std::vector<std::vector<cv::Point>> contours;
  std::vector<cv::Vec4i> hierarchy;
  cv::findContours(hard, contours, hierarchy, cv::RETR_CCOMP,
                   cv::CHAIN_APPROX_SIMPLE);
  for (size_t i = 0; i < contours.size(); ++i) {
    if (hierarchy[i][3] < 0 || cv::contourArea(contours[i]) >= max_area) {
      continue;
    }
    const int index = static_cast<int>(i);
    cv::drawContours(hard, contours, index, cv::Scalar(255), cv::FILLED);
    if (soft) {
      cv::drawContours(*soft, contours, index, cv::Scalar(255), cv::FILLED);
    }
  }
}

// Pinholes: smaller than this many square palm widths.
constexpr double kPinholeArea = 0.012;

}  // namespace

cv::Rect DrawHand(fsm::Gesture gesture, const HandPose& pose,
                  const HandLook& look, uint8_t label, cv::Mat& radiance,
                  cv::Mat& mask) {
  if (radiance.empty() || radiance.type() != CV_32FC3 ||
      mask.type() != CV_8UC1 || mask.size() != radiance.size() ||
      !Finite(pose) || !(pose.palm_width > 0)) {
    return {};
  }
  const HandGeometry g = BuildHand(gesture, pose, look.glove);
  // The patch: the hand's extent plus a margin for anti-aliasing.
  const cv::Rect image(0, 0, radiance.cols, radiance.rows);
  const float kMaxExtent = 1e6f;
  if (!(g.extent.width < kMaxExtent && g.extent.height < kMaxExtent) ||
      std::abs(g.extent.x) > kMaxExtent || std::abs(g.extent.y) > kMaxExtent) {
    return {};
  }
  const cv::Rect full(static_cast<int>(std::floor(g.extent.x)) - 2,
                      static_cast<int>(std::floor(g.extent.y)) - 2,
                      static_cast<int>(std::ceil(g.extent.width)) + 5,
                      static_cast<int>(std::ceil(g.extent.height)) + 5);
  const cv::Rect patch = full & image;
  if (patch.empty()) return {};

  const PatchPainter painter(patch.tl());
  cv::Mat hard(patch.size(), CV_8UC1, cv::Scalar(0));
  painter.Coverage(g, hard, cv::LINE_8);
  const cv::Rect box = cv::boundingRect(hard);
  if (box.empty()) return {};
  cv::Mat soft(patch.size(), CV_8UC1, cv::Scalar(0));
  painter.Coverage(g, soft, cv::LINE_AA);
  FillPinholes(hard, &soft, kPinholeArea * pose.palm_width * pose.palm_width);
  // OpenCV's anti-aliased edges can reach 2 px out; keep them within 1 px
  // of the hard coverage.
  cv::Mat near_hand;
  cv::dilate(hard, near_hand, cv::Mat::ones(3, 3, CV_8U));
  soft &= near_hand;
  cv::Mat tone(patch.size(), CV_8UC1, cv::Scalar(kToneBase));
  painter.Tone(g, std::max(1.f, 0.035f * pose.palm_width), tone);

  // Light from above (across the whole hand, not just the visible part)
  // and the side turned away by yaw darker.
  const float side = 0.22f * std::sin(std::clamp(pose.yaw, -1.5f, 1.5f));
  const float cx = g.extent.x + 0.5f * g.extent.width;
  const float inv_half_w = 2.f / std::max(g.extent.width, 1.f);
  const float inv_h = 1.f / std::max(g.extent.height, 1.f);
  for (int y = 0; y < patch.height; ++y) {
    const uint8_t* h = hard.ptr<uint8_t>(y);
    const uint8_t* a = soft.ptr<uint8_t>(y);
    const uint8_t* t = tone.ptr<uint8_t>(y);
    cv::Vec3f* r = radiance.ptr<cv::Vec3f>(patch.y + y) + patch.x;
    uint8_t* m = mask.ptr<uint8_t>(patch.y + y) + patch.x;
    const float v = (static_cast<float>(patch.y + y) - g.extent.y) * inv_h;
    const float light = 1.12f - 0.24f * std::clamp(v, 0.f, 1.f);
    for (int x = 0; x < patch.width; ++x) {
      if (h[x]) m[x] = label;
      if (!a[x]) continue;
      const float u = std::clamp(
          (static_cast<float>(patch.x + x) - cx) * inv_half_w, -1.f, 1.f);
      const float shade =
          light * (1.f - side * u) * static_cast<float>(t[x]) / kToneBase;
      const float alpha = static_cast<float>(a[x]) / 255.f;
      for (int c = 0; c < 3; ++c) {
        const float value = std::clamp(look.colour[c] * shade, 0.f, 1.f);
        r[x][c] += alpha * (value - r[x][c]);
      }
    }
  }
  return box + patch.tl();
}

std::vector<std::vector<cv::Point2f>> HandOutline(fsm::Gesture gesture,
                                                  const HandPose& pose) {
  if (!Finite(pose) || !(pose.palm_width > 0)) return {};
  // Rasterise at `scale` x: image x maps to scale * (x + 0.5) - 0.5.
  const float scale = std::clamp(1600.f / pose.palm_width, 1.f, 4.f);
  HandPose fine = pose;
  fine.wrist =
      scale * (pose.wrist + cv::Point2f(0.5f, 0.5f)) - cv::Point2f(0.5f, 0.5f);
  fine.palm_width = scale * pose.palm_width;
  const HandGeometry g = BuildHand(gesture, fine, /*glove=*/false);
  if (!(g.extent.width < 8192 && g.extent.height < 8192)) return {};
  const cv::Point origin(static_cast<int>(std::floor(g.extent.x)) - 2,
                         static_cast<int>(std::floor(g.extent.y)) - 2);
  const cv::Size size(static_cast<int>(std::ceil(g.extent.width)) + 5,
                      static_cast<int>(std::ceil(g.extent.height)) + 5);
  cv::Mat hard(size, CV_8UC1, cv::Scalar(0));
  PatchPainter(origin).Coverage(g, hard, cv::LINE_8);
  FillPinholes(hard, nullptr, kPinholeArea * fine.palm_width * fine.palm_width);

  std::vector<std::vector<cv::Point>> contours;
  std::vector<cv::Vec4i> hierarchy;
  cv::findContours(hard, contours, hierarchy, cv::RETR_CCOMP,
                   cv::CHAIN_APPROX_NONE);
  std::vector<std::vector<cv::Point2f>> outer, holes;
  for (size_t i = 0; i < contours.size(); ++i) {
    std::vector<cv::Point> simple;
    cv::approxPolyDP(contours[i], simple, 0.6, true);
    std::vector<cv::Point2f> poly;
    poly.reserve(simple.size());
    for (const cv::Point& p : simple) {
      poly.emplace_back(
          (static_cast<float>(p.x + origin.x) + 0.5f) / scale - 0.5f,
          (static_cast<float>(p.y + origin.y) + 0.5f) / scale - 0.5f);
    }
    (hierarchy[i][3] < 0 ? outer : holes).push_back(std::move(poly));
  }
  for (auto& h : holes) outer.push_back(std::move(h));
  return outer;
}

}  // namespace diverlink::sim
