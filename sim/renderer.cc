// SPDX-License-Identifier: Apache-2.0

#include "sim/renderer.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <random>
#include <utility>

#include "opencv2/imgcodecs.hpp"
#include "opencv2/imgproc.hpp"
#include "sim/actors.h"
#include "sim/hand.h"
#include "sim/texture.h"

namespace diverlink::sim {
namespace {

constexpr int kMipLevels = 6;
constexpr int kNoiseTiles = 4;
// Sine of the critical angle of water: rays steeper than this through the
// surface see the sky (Snell's window); flatter ones are totally reflected.
constexpr float kSnellWindowCos = 0.66f;

// A texture with its mip chain, sampled by physical coordinates.
struct MipTexture {
  std::vector<cv::Mat> levels;  // CV_32FC3.
  float metres_per_pixel = 0.01f;

  explicit MipTexture(Texture t) : metres_per_pixel(t.metres_per_pixel) {
    levels.push_back(std::move(t.colour));
    for (int i = 1; i < kMipLevels; ++i) {
      const cv::Mat& prev = levels.back();
      if (prev.cols < 8 || prev.rows < 8) break;
      cv::Mat next;
      cv::resize(prev, next, cv::Size(prev.cols / 2, prev.rows / 2), 0, 0,
                 cv::INTER_AREA);
      levels.push_back(std::move(next));
    }
  }

  // The colour at (u, v) metres for a pixel covering `footprint_m`.
  cv::Vec3f Sample(float u, float v, float footprint_m) const {
    const float texels = footprint_m / metres_per_pixel;
    int level = texels <= 1.0f ? 0 : static_cast<int>(std::log2(texels));
    level = std::min(level, static_cast<int>(levels.size()) - 1);
    const cv::Mat& m = levels[level];
    const float scale = metres_per_pixel * static_cast<float>(1 << level);
    int x = static_cast<int>(std::floor(u / scale)) % m.cols;
    int y = static_cast<int>(std::floor(v / scale)) % m.rows;
    if (x < 0) x += m.cols;
    if (y < 0) y += m.rows;
    return m.at<cv::Vec3f>(y, x);
  }
};

Texture FloorTexture(Floor floor, uint64_t seed) {
  switch (floor) {
    case Floor::kPoolTiles:
      return PoolFloor(seed);
    case Floor::kSand:
      return Sand(seed);
    case Floor::kRock:
      return Rock(seed);
    case Floor::kCoral:
      return Coral(seed);
  }
  return Sand(seed);
}

cv::Vec3f Mul(const cv::Vec3f& a, const cv::Vec3f& b) {
  return {a[0] * b[0], a[1] * b[1], a[2] * b[2]};
}

}  // namespace

struct Renderer::Impl {
  Intrinsics k;
  Environment env;
  MipTexture floor;
  MipTexture wall;
  MipTexture surface;
  Caustics caustics;
  // Sensor noise tiles, split into the positive and the negative part.
  std::array<cv::Mat, kNoiseTiles> noise_up;    // CV_8UC3.
  std::array<cv::Mat, kNoiseTiles> noise_down;  // CV_8UC3.

  // The background of the cached camera pose: out = base + caustic_gain * c
  // where c is the caustics pattern sampled at caustic_map.
  std::optional<CameraPose> cached_pose;
  cv::Mat base;          // CV_32FC3.
  cv::Mat caustic_gain;  // CV_32FC3.
  cv::Mat caustic_map;   // CV_16SC2 + caustic_frac: caustics texel coords.
  cv::Mat caustic_frac;
  cv::Mat range;  // CV_32FC1, metres to the background.
  cv::Scalar white_balance = cv::Scalar::all(1);  // Per-channel camera gain.
  cv::Mat motion_kernel;  // CV_32F; empty: no motion blur.

  cv::Mat radiance;  // CV_32FC3, the frame being drawn.
  cv::Mat caustic;   // CV_32FC1.
  cv::Mat caustic_padded;
  cv::Mat caustic3;  // CV_32FC3.
  cv::Mat labels;    // CV_8UC1.

  Impl(const Intrinsics& intrinsics, const Environment& environment)
      : k(intrinsics),
        env(environment),
        floor(FloorTexture(environment.floor, environment.seed)),
        wall(PoolWall(environment.seed + 1)),
        surface(SurfaceFromBelow(environment.seed + 2)),
        caustics(environment.seed + 3) {
    if (environment.motion_blur_px > 0) {
      // A normalised line of the streak's length through the kernel's
      // centre.
      const int size =
          2 * static_cast<int>(std::ceil(environment.motion_blur_px / 2)) + 1;
      motion_kernel = cv::Mat::zeros(size, size, CV_32F);
      const cv::Point2f c((size - 1) / 2.0f, (size - 1) / 2.0f);
      const cv::Point2f d(std::cos(environment.motion_blur_angle),
                          std::sin(environment.motion_blur_angle));
      const float half = environment.motion_blur_px / 2;
      cv::line(motion_kernel, c - d * half, c + d * half, cv::Scalar(1), 1,
               cv::LINE_AA);
      motion_kernel /= cv::sum(motion_kernel)[0];
    }
    // Sensor noise in 8-bit steps, drawn once: each frame picks a tile and
    // a row offset.
    cv::RNG rng(environment.seed * 7919 + 11);
    const double sigma = 255.0 * environment.sensor_noise;
    for (int i = 0; i < kNoiseTiles; ++i) {
      cv::Mat n(k.height, k.width, CV_16SC3);
      rng.fill(n, cv::RNG::NORMAL, 0.0, sigma);
      n.convertTo(noise_up[i], CV_8UC3);  // max(n, 0)
      cv::Mat negated = -n;
      negated.convertTo(noise_down[i], CV_8UC3);  // max(-n, 0)
    }
  }

  void CastBackground(const CameraPose& pose);
  void Compose(double time_s);
  void DrawMarineSnow(std::mt19937_64& rng);
  cv::Mat Finish(std::mt19937_64& rng, double time_s);
};

void Renderer::Impl::CastBackground(const CameraPose& pose) {
  base.create(k.height, k.width, CV_32FC3);
  caustic_gain.create(k.height, k.width, CV_32FC3);
  caustic_map.create(k.height, k.width, CV_32FC2);
  range.create(k.height, k.width, CV_32FC1);
  const Water& w = env.water;
  const bool pool = env.preset == Preset::kPool;
  const float caustic_scale = 1.0f / caustics.metres_per_pixel();
  const Eigen::Vector3f& c = pose.position;
  const float floor_z = -env.floor_depth_m;
  // Caustics coordinates wrapped into the pattern, which Compose pads by one
  // texel, so that the per-frame remap never leaves it.
  const float period = static_cast<float>(caustics.At(0).cols);
  auto WrapUv = [period](float u, float v) {
    u -= period * std::floor(u / period);
    v -= period * std::floor(v / period);
    return cv::Vec2f(std::min(u, period - 1e-3f), std::min(v, period - 1e-3f));
  };

  for (int y = 0; y < k.height; ++y) {
    auto* base_row = base.ptr<cv::Vec3f>(y);
    auto* gain_row = caustic_gain.ptr<cv::Vec3f>(y);
    auto* map_row = caustic_map.ptr<cv::Vec2f>(y);
    auto* range_row = range.ptr<float>(y);
    for (int x = 0; x < k.width; ++x) {
      const Eigen::Vector3f ray =
          (pose.rotation *
           Eigen::Vector3f((static_cast<float>(x) + 0.5f - k.cx) / k.fx,
                           (static_cast<float>(y) + 0.5f - k.cy) / k.fy, 1.0f))
              .normalized();
      // The nearest surface the ray meets.
      float t = w.max_range_m;
      enum { kOpen, kFloor, kWall, kSurface } hit = kOpen;
      Eigen::Vector2f uv(0, 0);
      if (ray.z() < -1e-4f) {
        const float tf = (floor_z - c.z()) / ray.z();
        if (tf > 0 && tf < t) {
          t = tf;
          hit = kFloor;
        }
      } else if (ray.z() > 1e-4f) {
        const float ts = -c.z() / ray.z();
        if (ts > 0 && ts < t) {
          t = ts;
          hit = kSurface;
        }
      }
      if (pool) {
        auto wall_hit = [&](float tw, float u_coord_axis) {
          if (tw > 0 && tw < t) {
            t = tw;
            hit = kWall;
            uv = Eigen::Vector2f(u_coord_axis, 0);
          }
        };
        if (ray.x() > 1e-4f) {
          const float tw = (env.pool_half_width_m - c.x()) / ray.x();
          wall_hit(tw, c.y() + tw * ray.y());
        } else if (ray.x() < -1e-4f) {
          const float tw = (-env.pool_half_width_m - c.x()) / ray.x();
          wall_hit(tw, c.y() + tw * ray.y());
        }
        if (ray.y() > 1e-4f) {
          const float tw = (env.pool_far_wall_m - c.y()) / ray.y();
          wall_hit(tw, c.x() + tw * ray.x());
        }
      }
      const Eigen::Vector3f p = c + t * ray;
      // How many metres of surface one pixel covers here (for mip-mapping).
      const float pixel_m = t / k.fx;
      cv::Vec3f albedo(0, 0, 0);
      float caustic_strength = 0;
      cv::Vec2f caustic_uv(0, 0);
      switch (hit) {
        case kOpen:
          break;
        case kFloor: {
          const float slant = std::max(0.05f, -ray.z());
          albedo = floor.Sample(p.x(), p.y(), pixel_m / slant);
          caustic_strength = env.caustics;
          caustic_uv = WrapUv(p.x() * caustic_scale, p.y() * caustic_scale);
          break;
        }
        case kWall:
          albedo = wall.Sample(uv.x(), -p.z(), pixel_m * 2.0f) * 0.8f;
          break;
        case kSurface: {
          const float up = ray.z();
          const cv::Vec3f ripple =
              surface.Sample(p.x(), p.y(), pixel_m / std::max(0.05f, up));
          if (up > kSnellWindowCos) {
            // Sky through the surface: bright, lit directly.
            albedo = ripple * 1.6f;
          } else {
            // Total internal reflection: a dim mirror of the water below.
            albedo = Mul(ripple, w.veiling_light) * 0.7f;
          }
          caustic_strength = 0.6f * env.caustics;
          caustic_uv = WrapUv(p.x() * caustic_scale * 0.5f,
                              p.y() * caustic_scale * 0.5f);
          break;
        }
      }
      const float r = hit == kOpen ? w.max_range_m : t;
      const cv::Vec3f seen = SeenThroughWater(w, albedo, r);
      const cv::Vec3f veil = SeenThroughWater(w, cv::Vec3f(0, 0, 0), r);
      const cv::Vec3f direct = seen - veil;
      base_row[x] = veil + direct * (1.0f - caustic_strength);
      gain_row[x] = direct * caustic_strength;
      map_row[x] = caustic_uv;
      range_row[x] = r;
    }
  }
  // The camera's white balance, from the background it sees.
  const cv::Scalar mean = cv::mean(base) + cv::mean(caustic_gain);
  const double grey = (mean[0] + mean[1] + mean[2]) / 3.0;
  for (int ch = 0; ch < 3; ++ch) {
    white_balance[ch] = std::clamp(
        std::pow(grey / std::max(mean[ch], 1e-3), env.white_balance), 0.5, 4.0);
  }
  // Fixed-point maps make the per-frame remap about twice as fast.
  cv::Mat float_map = caustic_map;
  cv::convertMaps(float_map, cv::noArray(), caustic_map, caustic_frac,
                  CV_16SC2);
  cached_pose = pose;
}

void Renderer::Impl::Compose(double time_s) {
  cv::copyMakeBorder(caustics.At(time_s), caustic_padded, 0, 1, 0, 1,
                     cv::BORDER_WRAP);
  cv::remap(caustic_padded, caustic, caustic_map, caustic_frac,
            cv::INTER_LINEAR, cv::BORDER_REPLICATE);
  cv::cvtColor(caustic, caustic3, cv::COLOR_GRAY2BGR);
  cv::multiply(caustic_gain, caustic3, radiance);
  cv::add(radiance, base, radiance);
}

void Renderer::Impl::DrawMarineSnow(std::mt19937_64& rng) {
  if (env.marine_snow <= 0) return;
  std::uniform_real_distribution<float> ux(0, static_cast<float>(k.width));
  std::uniform_real_distribution<float> uy(0, static_cast<float>(k.height));
  std::uniform_real_distribution<float> near(0.3f, 3.0f);
  const Water& w = env.water;
  for (int i = 0; i < env.marine_snow; ++i) {
    const float d = near(rng);
    const cv::Vec3f colour =
        SeenThroughWater(w, cv::Vec3f(0.9f, 0.9f, 0.85f), d);
    const int radius = std::max(1, static_cast<int>(std::lround(1.5f / d)));
    cv::circle(radiance,
               cv::Point(static_cast<int>(ux(rng)), static_cast<int>(uy(rng))),
               radius, cv::Scalar(colour[0], colour[1], colour[2]), cv::FILLED);
  }
}

cv::Mat Renderer::Impl::Finish(std::mt19937_64& rng, double time_s) {
  const double gain = 1.0 + env.light_flicker * (std::sin(time_s * 1.3) +
                                                 0.5 * std::sin(time_s * 3.1));
  cv::multiply(radiance, white_balance * (255.0 * gain), radiance);
  cv::Mat out;
  radiance.convertTo(out, CV_8UC3);
  // The lens and the water's forward scatter soften every edge a little;
  // sensor noise comes after the optics.
  cv::GaussianBlur(out, out, cv::Size(3, 3), 0.8);
  if (!motion_kernel.empty()) cv::filter2D(out, out, -1, motion_kernel);
  // Noise as a saturating add of its positive part and subtract of its
  // negative part, from a random tile at a random row offset.
  const int tile = std::uniform_int_distribution<int>(0, kNoiseTiles - 1)(rng);
  const int shift = std::uniform_int_distribution<int>(0, k.height - 1)(rng);
  const cv::Rect top(0, shift, k.width, k.height - shift);
  const cv::Rect rest(0, 0, k.width, shift);
  cv::Mat out_top = out(cv::Rect(0, 0, k.width, k.height - shift));
  cv::add(out_top, noise_up[tile](top), out_top);
  cv::subtract(out_top, noise_down[tile](top), out_top);
  if (shift > 0) {
    cv::Mat out_rest = out(cv::Rect(0, k.height - shift, k.width, shift));
    cv::add(out_rest, noise_up[tile](rest), out_rest);
    cv::subtract(out_rest, noise_down[tile](rest), out_rest);
  }
  if (env.jpeg_quality > 0) {
    std::vector<uchar> jpeg;
    cv::imencode(".jpg", out, jpeg,
                 {cv::IMWRITE_JPEG_QUALITY, env.jpeg_quality});
    out = cv::imdecode(jpeg, cv::IMREAD_COLOR);
  }
  return out;
}

Renderer::Renderer(const Intrinsics& intrinsics, const Environment& environment)
    : impl_(std::make_unique<Impl>(intrinsics, environment)) {}

Renderer::~Renderer() = default;

const cv::Mat& Renderer::labels() const { return impl_->labels; }
const Intrinsics& Renderer::intrinsics() const { return impl_->k; }
const Environment& Renderer::environment() const { return impl_->env; }

cv::Mat Renderer::Render(const WorldState& world, int64_t frame,
                         FrameTruth* truth) {
  Impl& m = *impl_;
  if (!m.cached_pose || !(*m.cached_pose == world.camera)) {
    m.CastBackground(world.camera);
  }
  m.Compose(world.time_s);
  m.labels.create(m.k.height, m.k.width, CV_8UC1);
  m.labels.setTo(0);
  DrawActors(world, m.k, m.env.water, m.radiance, m.labels, truth);
  std::mt19937_64 rng(m.env.seed * 0x9e3779b97f4a7c15ull +
                      static_cast<uint64_t>(frame) * 0xbf58476d1ce4e5b9ull);
  m.DrawMarineSnow(rng);
  return m.Finish(rng, world.time_s);
}

}  // namespace diverlink::sim
