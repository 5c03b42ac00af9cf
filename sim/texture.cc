// SPDX-License-Identifier: Apache-2.0

#include "sim/texture.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <iterator>
#include <random>
#include <vector>

#include "opencv2/core.hpp"
#include "opencv2/imgproc.hpp"

namespace diverlink::sim {
namespace {

constexpr double kPi = 3.14159265358979323846;

// --- Randomness --------------------------------------------------------------

// SplitMix64 finaliser: decorrelates the sub-seeds derived from one seed.
uint64_t Mix(uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

// A seed for one component (`salt`) of the texture made from `seed`.
uint64_t SubSeed(uint64_t seed, uint64_t salt) {
  return Mix(seed ^ Mix(salt * 0xD1B54A32D192ED03ull));
}

// std::mt19937_64's output is fixed by the standard; the distributions in
// <random> are not, so values are derived from the raw bits here.
class Rng {
 public:
  explicit Rng(uint64_t seed) : engine_(seed) {}

  // Uniform in [0, 1).
  double Uniform() { return static_cast<double>(engine_() >> 11) * 0x1.0p-53; }
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform(); }
  uint64_t Bits() { return engine_(); }
  // Uniform integer in [0, n), n >= 1.
  int Below(int n) {
    return static_cast<int>(Uniform() * static_cast<double>(n)) % n;
  }
  // Roughly normal, mean 0, standard deviation 1 (sum of uniforms).
  double Gauss() {
    double sum = 0.0;
    for (int i = 0; i < 4; ++i) sum += Uniform();
    return (sum - 2.0) * std::sqrt(3.0);
  }

 private:
  std::mt19937_64 engine_;
};

// --- Small numeric helpers ---------------------------------------------------

inline float Clamp01(float v) { return std::min(1.0f, std::max(0.0f, v)); }

inline float SmoothStep(float e0, float e1, float v) {
  const float t = Clamp01((v - e0) / (e1 - e0));
  return t * t * (3.0f - 2.0f * t);
}

// Positive remainder of a by n.
int Wrap(int a, int n) {
  const int r = a % n;
  return r < 0 ? r + n : r;
}

double WrapD(double a, double n) {
  double r = std::fmod(a, n);
  if (r < 0.0) r += n;
  if (r >= n) r = 0.0;
  return r;
}

// Cubic B-spline weights for the four lattice points around fraction f.
void BSplineWeights(float f, float w[4]) {
  const float f2 = f * f;
  const float f3 = f2 * f;
  const float g = 1.0f - f;
  w[0] = g * g * g / 6.0f;
  w[1] = (3.0f * f3 - 6.0f * f2 + 4.0f) / 6.0f;
  w[2] = (-3.0f * f3 + 3.0f * f2 + 3.0f * f + 1.0f) / 6.0f;
  w[3] = f3 / 6.0f;
}

// Rescales a CV_32FC1 image so that its minimum is 0 and its maximum 1.
void Normalise01(cv::Mat* m) {
  double lo = 0.0;
  double hi = 0.0;
  cv::minMaxLoc(*m, &lo, &hi);
  if (hi - lo < 1e-12) {
    m->setTo(0.5);
    return;
  }
  m->convertTo(*m, CV_32F, 1.0 / (hi - lo), -lo / (hi - lo));
  // Rounding can leave the extremes a hair outside [0,1].
  cv::max(*m, 0.0, *m);
  cv::min(*m, 1.0, *m);
}

// out[x] += w0 * r0[x] + w1 * r1[x] + w2 * r2[x] + w3 * r3[x]. Written in
// blocks of 8 with non-aliasing pointers so that GCC vectorises it at -O2.
void AddWeightedRows(float* __restrict out, const float* __restrict r0,
                     const float* __restrict r1, const float* __restrict r2,
                     const float* __restrict r3, float w0, float w1, float w2,
                     float w3, int n) {
  int x = 0;
  for (; x + 8 <= n; x += 8) {
    for (int k = 0; k < 8; ++k) {
      out[x + k] +=
          w0 * r0[x + k] + w1 * r1[x + k] + w2 * r2[x + k] + w3 * r3[x + k];
    }
  }
  for (; x < n; ++x) {
    out[x] += w0 * r0[x] + w1 * r1[x] + w2 * r2[x] + w3 * r3[x];
  }
}

// --- Tileable noise ----------------------------------------------------------

// fBm of periodic value noise: octave k has cells0 * 2^k lattice cells along
// each side of the size x size image. Result in [0,1] (min-max rescaled).
cv::Mat Noise(uint64_t seed, int size, int cells0, int octaves) {
  Rng rng(Mix(seed));
  cv::Mat acc(size, size, CV_32F, cv::Scalar(0));
  std::vector<float> lattice;
  std::vector<float> rows;  // Lattice rows interpolated along x.
  std::vector<float> padded;
  std::vector<int> idx(static_cast<size_t>(size) * 4);
  std::vector<float> wts(static_cast<size_t>(size) * 4);
  float amplitude = 1.0f;
  for (int octave = 0; octave < octaves; ++octave) {
    const int64_t cells64 = static_cast<int64_t>(cells0) << octave;
    if (octave > 0 && cells64 > size) break;  // Finer than a pixel.
    const int cells = static_cast<int>(cells64);
    lattice.resize(static_cast<size_t>(cells) * cells);
    for (size_t k = 0; k < lattice.size(); k += 2) {
      // Two 24-bit values per draw: the RNG dominates fine octaves.
      const uint64_t bits = rng.Bits();
      lattice[k] = static_cast<float>(bits >> 40) * 0x1.0p-24f;
      if (k + 1 < lattice.size()) {
        lattice[k + 1] =
            static_cast<float>((bits >> 8) & 0xFFFFFFu) * 0x1.0p-24f;
      }
    }
    // Taps and weights, the same along x and y (the image is square).
    for (int x = 0; x < size; ++x) {
      const double u = static_cast<double>(x) * cells / size;
      const int i = static_cast<int>(std::floor(u));
      BSplineWeights(static_cast<float>(u - i),
                     &wts[static_cast<size_t>(x) * 4]);
      for (int k = 0; k < 4; ++k) {
        idx[static_cast<size_t>(x) * 4 + k] = Wrap(i - 1 + k, cells);
      }
    }
    rows.assign(static_cast<size_t>(cells) * size, 0.0f);
    const int spacing = size / cells;
    const bool regular = spacing * cells == size;
    padded.resize(static_cast<size_t>(cells) + 3);
    for (int j = 0; j < cells; ++j) {
      const float* lat = &lattice[static_cast<size_t>(j) * cells];
      float* out = &rows[static_cast<size_t>(j) * size];
      if (regular) {
        // Whole pixels per cell: the weights repeat every `spacing` pixels,
        // so each cell is a short contiguous loop without gathers.
        for (int i = 0; i < cells + 3; ++i) {
          padded[static_cast<size_t>(i)] = lat[Wrap(i - 1, cells)];
        }
        for (int i = 0; i < cells; ++i) {
          const float l0 = padded[static_cast<size_t>(i)];
          const float l1 = padded[static_cast<size_t>(i) + 1];
          const float l2 = padded[static_cast<size_t>(i) + 2];
          const float l3 = padded[static_cast<size_t>(i) + 3];
          float* o = out + static_cast<size_t>(i) * spacing;
          for (int k = 0; k < spacing; ++k) {
            const float* w = &wts[static_cast<size_t>(k) * 4];
            o[k] = w[0] * l0 + w[1] * l1 + w[2] * l2 + w[3] * l3;
          }
        }
        continue;
      }
      for (int x = 0; x < size; ++x) {
        const int* ix = &idx[static_cast<size_t>(x) * 4];
        const float* w = &wts[static_cast<size_t>(x) * 4];
        out[x] = w[0] * lat[ix[0]] + w[1] * lat[ix[1]] + w[2] * lat[ix[2]] +
                 w[3] * lat[ix[3]];
      }
    }
    for (int y = 0; y < size; ++y) {
      const int* iy = &idx[static_cast<size_t>(y) * 4];
      const float* w = &wts[static_cast<size_t>(y) * 4];
      const float* r0 = &rows[static_cast<size_t>(iy[0]) * size];
      const float* r1 = &rows[static_cast<size_t>(iy[1]) * size];
      const float* r2 = &rows[static_cast<size_t>(iy[2]) * size];
      const float* r3 = &rows[static_cast<size_t>(iy[3]) * size];
      float* out = acc.ptr<float>(y);
      const float w0 = amplitude * w[0];
      const float w1 = amplitude * w[1];
      const float w2 = amplitude * w[2];
      const float w3 = amplitude * w[3];
      AddWeightedRows(out, r0, r1, r2, r3, w0, w1, w2, w3, size);
    }
    amplitude *= 0.5f;
  }
  Normalise01(&acc);
  return acc;
}

// --- Periodic image operations -----------------------------------------------

// Per-pixel white noise in [0,1), size x size.
cv::Mat WhiteNoise(uint64_t seed, int size) {
  Rng rng(Mix(seed));
  cv::Mat out(size, size, CV_32F);
  float* p = out.ptr<float>(0);  // Freshly allocated: continuous.
  const size_t n = static_cast<size_t>(size) * size;
  for (size_t k = 0; k < n; k += 2) {
    const uint64_t bits = rng.Bits();
    p[k] = static_cast<float>(bits >> 40) * 0x1.0p-24f;
    if (k + 1 < n)
      p[k + 1] = static_cast<float>((bits >> 8) & 0xFFFFFFu) * 0x1.0p-24f;
  }
  return out;
}

// A smooth periodic displacement field, as cv::remap maps: pixel (x, y)
// samples (x + a (wx - 0.5), y + a (wy - 0.5)), wx and wy in [0,1].
struct Warp {
  cv::Mat map_x;
  cv::Mat map_y;
};

Warp MakeWarp(const cv::Mat& wx, const cv::Mat& wy, float amplitude) {
  Warp warp{cv::Mat(wx.size(), CV_32F), cv::Mat(wx.size(), CV_32F)};
  for (int y = 0; y < wx.rows; ++y) {
    const float* px = wx.ptr<float>(y);
    const float* py = wy.ptr<float>(y);
    float* mx = warp.map_x.ptr<float>(y);
    float* my = warp.map_y.ptr<float>(y);
    for (int x = 0; x < wx.cols; ++x) {
      mx[x] = static_cast<float>(x) + amplitude * (px[x] - 0.5f);
      my[x] = static_cast<float>(y) + amplitude * (py[x] - 0.5f);
    }
  }
  return warp;
}

// Samples a periodic image through a warp, wrapping around its edges.
cv::Mat Warped(const cv::Mat& src, const Warp& warp) {
  cv::Mat out;
  cv::remap(src, out, warp.map_x, warp.map_y, cv::INTER_LINEAR,
            cv::BORDER_WRAP);
  return out;
}

// Upsamples a periodic image by an integer factor (bilinear, wrapping).
cv::Mat UpsampleWrap(const cv::Mat& src, int factor) {
  const cv::Size size(src.cols * factor, src.rows * factor);
  cv::Mat map_x(size, CV_32F);
  cv::Mat map_y(size, CV_32F);
  const float inv = 1.0f / static_cast<float>(factor);
  for (int y = 0; y < size.height; ++y) {
    float* mx = map_x.ptr<float>(y);
    float* my = map_y.ptr<float>(y);
    const float sy = (static_cast<float>(y) + 0.5f) * inv - 0.5f;
    for (int x = 0; x < size.width; ++x) {
      mx[x] = (static_cast<float>(x) + 0.5f) * inv - 0.5f;
      my[x] = sy;
    }
  }
  cv::Mat out;
  cv::remap(src, out, map_x, map_y, cv::INTER_LINEAR, cv::BORDER_WRAP);
  return out;
}

// Central differences with wrap-around: d/dx and d/dy of a CV_32FC1 image.
void GradientWrap(const cv::Mat& h, cv::Mat* gx, cv::Mat* gy) {
  *gx = cv::Mat(h.size(), CV_32F);
  *gy = cv::Mat(h.size(), CV_32F);
  const int w = h.cols;
  const int n = h.rows;
  for (int y = 0; y < n; ++y) {
    const float* up = h.ptr<float>(Wrap(y - 1, n));
    const float* mid = h.ptr<float>(y);
    const float* down = h.ptr<float>(Wrap(y + 1, n));
    float* ox = gx->ptr<float>(y);
    float* oy = gy->ptr<float>(y);
    for (int x = 0; x < w; ++x) {
      const int xl = x == 0 ? w - 1 : x - 1;
      const int xr = x == w - 1 ? 0 : x + 1;
      ox[x] = 0.5f * (mid[xr] - mid[xl]);
      oy[x] = 0.5f * (down[x] - up[x]);
    }
  }
}

// Root mean square of a CV_32FC1 image.
float Rms(const cv::Mat& m) {
  return static_cast<float>(
      std::sqrt(m.dot(m) / static_cast<double>(m.total())) + 1e-12);
}

// Component-wise (cv::Vec arithmetic saturates element by element, which
// costs more than the arithmetic itself in the pixel loops).
inline cv::Vec3f Lerp(const cv::Vec3f& a, const cv::Vec3f& b, float t) {
  return {a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t,
          a[2] + (b[2] - a[2]) * t};
}

inline cv::Vec3f Scale(const cv::Vec3f& a, float s) {
  return {a[0] * s, a[1] * s, a[2] * s};
}

inline cv::Vec3f Clamp01(const cv::Vec3f& c) {
  return {Clamp01(c[0]), Clamp01(c[1]), Clamp01(c[2])};
}

void Clamp01InPlace(cv::Mat* m) {
  cv::max(*m, 0.0, *m);
  cv::min(*m, 1.0, *m);
}

// --- Tiles -------------------------------------------------------------------

// One axis of a tile grid sampled at pixel centres: for each pixel, the tile
// index, the grout coverage (box-filtered over the pixel) and a bevel factor
// (slight darkening towards the tile edge).
struct TileAxis {
  std::vector<int> index;
  std::vector<float> grout;
  std::vector<float> bevel;
};

TileAxis MakeTileAxis(int pixels, double metres_per_pixel, double tile,
                      int tiles, double offset, double grout_m) {
  TileAxis axis;
  axis.index.resize(static_cast<size_t>(pixels));
  axis.grout.resize(static_cast<size_t>(pixels));
  axis.bevel.resize(static_cast<size_t>(pixels));
  const double period = tile * tiles;
  for (int x = 0; x < pixels; ++x) {
    const double u = WrapD((x + 0.5) * metres_per_pixel - offset, period);
    const int i = std::min(tiles - 1, static_cast<int>(u / tile));
    const double f = u - i * tile;
    const double edge = std::min(f, tile - f);  // Metres to the tile edge.
    const double edge_px = (edge - 0.5 * grout_m) / metres_per_pixel;
    axis.index[static_cast<size_t>(x)] = i;
    axis.grout[static_cast<size_t>(x)] =
        Clamp01(static_cast<float>(0.5 - edge_px));
    axis.bevel[static_cast<size_t>(x)] =
        1.0f -
        0.07f * std::exp(-static_cast<float>(std::max(0.0, edge_px)) / 1.2f);
  }
  return axis;
}

// Per-tile colours for a tiles_x x tiles_y grid of `base` tiles: a slight
// brightness variation and, rarely, a tile from a slightly different batch.
std::vector<cv::Vec3f> TileColours(Rng& rng, int tiles_x, int tiles_y,
                                   const cv::Vec3f& base, float spread) {
  std::vector<cv::Vec3f> colours(static_cast<size_t>(tiles_x) * tiles_y);
  for (cv::Vec3f& c : colours) {
    const float gain = 1.0f + spread * static_cast<float>(rng.Gauss());
    cv::Vec3f tint(1.0f + 0.008f * static_cast<float>(rng.Gauss()),
                   1.0f + 0.008f * static_cast<float>(rng.Gauss()),
                   1.0f + 0.008f * static_cast<float>(rng.Gauss()));
    if (rng.Uniform() < 0.03) {  // Replacement tile from another batch.
      tint = cv::Vec3f(1.02f, 0.99f, 0.96f) *
             static_cast<float>(rng.Uniform(0.93, 1.0));
    }
    c = cv::Vec3f(base[0] * tint[0], base[1] * tint[1], base[2] * tint[2]) *
        gain;
  }
  return colours;
}

}  // namespace

// --- Public noise ------------------------------------------------------------

cv::Mat TileableNoise(uint64_t seed, int size_px, int base_period_px,
                      int octaves) {
  if (size_px < 1) return {};
  const int period = std::clamp(base_period_px, 1, size_px);
  const int cells = std::max(
      1, static_cast<int>(std::lround(static_cast<double>(size_px) / period)));
  return Noise(SubSeed(seed, 0x4E4F495345ull), size_px, cells,
               std::max(1, octaves));
}

// --- Pool --------------------------------------------------------------------

Texture PoolFloor(uint64_t seed, float lane_spacing_m, float tile_m) {
  const double tile_req = std::clamp(static_cast<double>(tile_m), 0.02, 2.0);
  const double lane =
      std::max(static_cast<double>(lane_spacing_m), 2.0 * tile_req);
  const int tiles = std::max(2, static_cast<int>(std::lround(lane / tile_req)));
  const double tile = lane / tiles;
  // A power of two (so that mip chains stay periodic) with texels of at most
  // 6 mm where possible: 512 px for lane spacings of 1.6-3 m.
  int size = 64;
  while (size < 1024 && lane / size > 0.006) size *= 2;
  const double mpp = lane / size;
  constexpr double kGrout = 0.01;
  constexpr double kLaneWidth = 0.25;

  // The lane line: whole tile columns if that makes it within 6 cm of
  // 0.25 m wide (as real pools are tiled), else a 0.25 m stripe down the
  // middle of the middle tile column.
  const int lane_tiles = std::max(
      1, std::min(tiles - 1, static_cast<int>(std::lround(kLaneWidth / tile))));
  const bool whole_tiles = std::abs(lane_tiles * tile - kLaneWidth) <= 0.06;
  const int first_lane_tile = (tiles - (whole_tiles ? lane_tiles : 1)) / 2;
  const double stripe_centre = (first_lane_tile + 0.5) * tile;

  Rng rng(SubSeed(seed, 0x504F4F4C464Cull));
  const cv::Vec3f white(0.84f, 0.86f, 0.84f);
  const cv::Vec3f white_grout(0.6f, 0.62f, 0.62f);
  const cv::Vec3f dark(0.14f, 0.08f, 0.05f);
  const cv::Vec3f dark_grout(0.3f, 0.28f, 0.26f);
  const std::vector<cv::Vec3f> whites =
      TileColours(rng, tiles, tiles, white, 0.022f);
  const std::vector<cv::Vec3f> darks =
      TileColours(rng, tiles, tiles, dark, 0.06f);

  const TileAxis axis = MakeTileAxis(size, mpp, tile, tiles, 0.0, kGrout);
  std::vector<float> stripe(static_cast<size_t>(size), 0.0f);
  for (int x = 0; x < size; ++x) {
    float s = 0.0f;
    if (whole_tiles) {
      const int i = axis.index[static_cast<size_t>(x)];
      s = (i >= first_lane_tile && i < first_lane_tile + lane_tiles) ? 1.0f
                                                                     : 0.0f;
    } else {
      const double d = std::abs((x + 0.5) * mpp - stripe_centre);
      s = Clamp01(static_cast<float>(0.5 + (0.5 * kLaneWidth - d) / mpp));
    }
    stripe[static_cast<size_t>(x)] = s;
  }

  // Large soft stains and a faint glaze texture, so that it is not CG-flat.
  const cv::Mat dirt = Noise(SubSeed(seed, 1), size, 3, 5);
  const cv::Mat glaze = WhiteNoise(SubSeed(seed, 2), size);
  Texture tex{cv::Mat(size, size, CV_32FC3), static_cast<float>(mpp)};
  for (int y = 0; y < size; ++y) {
    const float* d = dirt.ptr<float>(y);
    const float* g = glaze.ptr<float>(y);
    cv::Vec3f* out = tex.colour.ptr<cv::Vec3f>(y);
    const size_t sy = static_cast<size_t>(y);
    const size_t row = static_cast<size_t>(axis.index[sy]) * tiles;
    for (int x = 0; x < size; ++x) {
      const size_t sx = static_cast<size_t>(x);
      const size_t t = row + static_cast<size_t>(axis.index[sx]);
      const float s = stripe[sx];
      const float shade = 0.95f + 0.08f * d[x];
      const float sheen = 1.0f + 0.02f * (g[x] - 0.5f);
      const cv::Vec3f tile_colour =
          Scale(Lerp(whites[t], darks[t], s),
                shade * sheen * axis.bevel[sx] * axis.bevel[sy]);
      const cv::Vec3f grout_colour =
          Scale(Lerp(white_grout, dark_grout, s), shade);
      const float grout = std::max(axis.grout[sx], axis.grout[sy]);
      out[x] = Clamp01(Lerp(tile_colour, grout_colour, grout));
    }
  }
  return tex;
}

Texture PoolWall(uint64_t seed) {
  constexpr int kSize = 512;
  constexpr double kPeriod = 2.0;
  constexpr double kMpp = kPeriod / kSize;
  constexpr int kTilesX = 8;   // 0.25 m wide.
  constexpr int kTilesY = 16;  // 0.125 m high.
  constexpr double kTileW = kPeriod / kTilesX;
  constexpr double kTileH = kPeriod / kTilesY;
  constexpr double kGrout = 0.008;

  Rng rng(SubSeed(seed, 0x504F4F4C574Cull));
  const cv::Vec3f white(0.82f, 0.85f, 0.83f);
  const cv::Vec3f band(0.3f, 0.14f, 0.06f);
  const cv::Vec3f grout_v(0.56f, 0.58f, 0.57f);
  const cv::Vec3f grout_h(0.42f, 0.44f, 0.44f);
  const std::vector<cv::Vec3f> whites =
      TileColours(rng, kTilesX, kTilesY, white, 0.03f);
  const std::vector<cv::Vec3f> bands =
      TileColours(rng, kTilesX, kTilesY, band, 0.06f);
  // A double band: two dark tile rows with two white rows between them.
  const int band_row_a = 1 + rng.Below(3);
  const int band_row_b = Wrap(band_row_a - 3, kTilesY);

  const TileAxis ay = MakeTileAxis(kSize, kMpp, kTileH, kTilesY, 0.0, kGrout);
  const TileAxis ax_even =
      MakeTileAxis(kSize, kMpp, kTileW, kTilesX, 0.0, kGrout);
  const TileAxis ax_odd =
      MakeTileAxis(kSize, kMpp, kTileW, kTilesX, 0.5 * kTileW, kGrout);
  const cv::Mat dirt = Noise(SubSeed(seed, 1), kSize, 4, 5);
  const cv::Mat glaze = WhiteNoise(SubSeed(seed, 2), kSize);

  Texture tex{cv::Mat(kSize, kSize, CV_32FC3), static_cast<float>(kMpp)};
  for (int y = 0; y < kSize; ++y) {
    const float* d = dirt.ptr<float>(y);
    const float* g = glaze.ptr<float>(y);
    cv::Vec3f* out = tex.colour.ptr<cv::Vec3f>(y);
    const int j = ay.index[static_cast<size_t>(y)];
    const TileAxis& ax = (j % 2 == 0) ? ax_even : ax_odd;
    const float gy = ay.grout[static_cast<size_t>(y)];
    const float by = ay.bevel[static_cast<size_t>(y)];
    const bool in_band = (j == band_row_a || j == band_row_b);
    for (int x = 0; x < kSize; ++x) {
      const size_t sx = static_cast<size_t>(x);
      const size_t t = static_cast<size_t>(j) * kTilesX + ax.index[sx];
      const float shade = 0.93f + 0.1f * d[x];
      const float sheen = 1.0f + 0.02f * (g[x] - 0.5f);
      const cv::Vec3f tile_colour = Scale(in_band ? bands[t] : whites[t],
                                          shade * sheen * ax.bevel[sx] * by);
      cv::Vec3f c = Lerp(tile_colour, Scale(grout_v, shade), ax.grout[sx]);
      c = Lerp(c, Scale(grout_h, shade), gy);
      out[x] = Clamp01(c);
    }
  }
  return tex;
}

// --- Natural floors ----------------------------------------------------------

namespace {

constexpr int kNaturalSize = 512;

// Sand at `mpp` metres per pixel. With `ripples` false the ripples are left
// out (a flatter sand for between coral heads).
cv::Mat MakeSand(uint64_t seed, int size, double mpp, bool ripples) {
  Rng rng(SubSeed(seed, 0x53414E44ull));
  const cv::Vec3f base(0.6f, 0.69f, 0.74f);
  const cv::Vec3f grey(0.63f, 0.65f, 0.65f);

  // Ripples: a plane wave with a whole number of periods across the tile
  // (so it stays periodic), bent by low-frequency noise so the crests meander.
  const double period_m = size * mpp;
  const double wavelength = rng.Uniform(0.075, 0.11);
  const double angle = rng.Uniform(-0.5, 0.5);
  const int kx = std::max(
      1,
      static_cast<int>(std::lround(period_m / wavelength * std::cos(angle))));
  const int ky =
      static_cast<int>(std::lround(period_m / wavelength * std::sin(angle)));
  const cv::Mat bend = Noise(SubSeed(seed, 1), size, 3, 3);
  const cv::Mat strength = Noise(SubSeed(seed, 3), size, 2, 3);
  const cv::Mat albedo = Noise(SubSeed(seed, 4), size, 4, 5);
  const cv::Mat tint = Noise(SubSeed(seed, 5), size, 3, 2);
  const cv::Mat grain = WhiteNoise(SubSeed(seed, 6), size);
  const cv::Mat clumps = Noise(SubSeed(seed, 7), size, size / 4, 1);
  const float kxf = static_cast<float>(2.0 * kPi * kx / size);
  const float kyf = static_cast<float>(2.0 * kPi * ky / size);

  cv::Mat out(size, size, CV_32FC3);
  for (int y = 0; y < size; ++y) {
    const float* b1 = bend.ptr<float>(y);
    const float* st = strength.ptr<float>(y);
    const float* al = albedo.ptr<float>(y);
    const float* ti = tint.ptr<float>(y);
    const float* gr = grain.ptr<float>(y);
    const float* cl = clumps.ptr<float>(y);
    cv::Vec3f* o = out.ptr<cv::Vec3f>(y);
    for (int x = 0; x < size; ++x) {
      float ripple = 0.0f;
      if (ripples) {
        const float phase = kxf * static_cast<float>(x) +
                            kyf * static_cast<float>(y) + 8.0f * (b1[x] - 0.5f);
        // Asymmetric ripple (gentle stoss side, steep lee side); shading is
        // what makes ripples visible from above.
        ripple = 0.12f * std::sin(phase + 0.6f * std::sin(phase)) *
                 SmoothStep(0.15f, 0.7f, st[x]);
      }
      const float light = 1.0f + ripple + 0.16f * (al[x] - 0.5f) +
                          0.16f * (gr[x] - 0.5f) + 0.1f * (cl[x] - 0.5f);
      o[x] = Scale(Lerp(base, grey, ti[x]), light);
    }
  }
  // Speckles: scattered dark mineral grains and pale shell fragments.
  const int speckles = size * size / 100;
  for (int i = 0; i < speckles; ++i) {
    const int x = rng.Below(size);
    const int y = rng.Below(size);
    const bool dark = rng.Uniform() < 0.6;
    const float f = dark ? static_cast<float>(rng.Uniform(0.45, 0.8))
                         : static_cast<float>(rng.Uniform(1.1, 1.25));
    const int r = rng.Uniform() < 0.25 ? 1 : 0;
    for (int dy = 0; dy <= r; ++dy) {
      for (int dx = 0; dx <= r; ++dx) {
        out.at<cv::Vec3f>(Wrap(y + dy, size), Wrap(x + dx, size)) *= f;
      }
    }
  }
  Clamp01InPlace(&out);
  return out;
}

// Rock: darker grey-brown relief, lit from one side, with cracks, algae and
// sand in the hollows.
cv::Mat MakeRock(uint64_t seed, int size) {
  Rng rng(SubSeed(seed, 0x524F434Bull));
  const cv::Mat wx = Noise(SubSeed(seed, 2), size, 4, 2);
  const cv::Mat wy = Noise(SubSeed(seed, 3), size, 4, 2);
  const Warp warp = MakeWarp(wx, wy, 0.1f * static_cast<float>(size));
  // Height: rounded boulders (fBm) with sharper crests (ridged noise).
  cv::Mat height = Noise(SubSeed(seed, 1), size, 3, 7);
  {
    const cv::Mat ridged = Noise(SubSeed(seed, 9), size, 6, 4);
    for (int y = 0; y < size; ++y) {
      float* h = height.ptr<float>(y);
      const float* r = ridged.ptr<float>(y);
      for (int x = 0; x < size; ++x) {
        h[x] = 0.7f * h[x] + 0.3f * (1.0f - std::abs(2.0f * r[x] - 1.0f));
      }
    }
  }
  height = Warped(height, warp);
  const cv::Mat crack = Warped(Noise(SubSeed(seed, 4), size, 3, 5), warp);
  const cv::Mat crack_mask = Noise(SubSeed(seed, 5), size, 4, 2);
  const cv::Mat algae = Noise(SubSeed(seed, 6), size, 5, 4);
  const cv::Mat spots = Noise(SubSeed(seed, 10), size, 64, 2);
  const cv::Mat hue = Noise(SubSeed(seed, 7), size, 3, 3);
  const cv::Mat grit = WhiteNoise(SubSeed(seed, 8), size);
  cv::Mat gx;
  cv::Mat gy;
  GradientWrap(height, &gx, &gy);
  // Slopes scaled so that the lighting term has a fixed contrast whatever
  // the noise statistics.
  const float relief = 0.2f / std::max(Rms(gx), Rms(gy));

  const cv::Vec3f brown(0.23f, 0.29f, 0.36f);
  const cv::Vec3f grey(0.28f, 0.3f, 0.31f);
  const cv::Vec3f green(0.2f, 0.31f, 0.27f);
  const cv::Vec3f pink(0.36f, 0.33f, 0.44f);  // Coralline algae crust.
  const cv::Vec3f sand(0.55f, 0.64f, 0.69f);
  const float sand_level = static_cast<float>(rng.Uniform(0.12, 0.2));

  cv::Mat out(size, size, CV_32FC3);
  for (int y = 0; y < size; ++y) {
    const float* h = height.ptr<float>(y);
    const float* cr = crack.ptr<float>(y);
    const float* cm = crack_mask.ptr<float>(y);
    const float* al = algae.ptr<float>(y);
    const float* sp = spots.ptr<float>(y);
    const float* hu = hue.ptr<float>(y);
    const float* gr = grit.ptr<float>(y);
    const float* sx = gx.ptr<float>(y);
    const float* sy = gy.ptr<float>(y);
    cv::Vec3f* o = out.ptr<cv::Vec3f>(y);
    for (int x = 0; x < size; ++x) {
      cv::Vec3f c = Lerp(grey, brown, hu[x]);
      // Algae and crusts grow in patches, speckled at the patch edges.
      const float speckle = SmoothStep(0.35f, 0.65f, sp[x]);
      c = Lerp(c, green, 0.6f * SmoothStep(0.55f, 0.75f, al[x]) * speckle);
      c = Lerp(c, pink,
               0.5f * SmoothStep(0.3f, 0.15f, al[x]) * (1.0f - speckle));
      // Light from the upper left: slopes facing it are brighter.
      const float lambert =
          std::clamp(1.0f - relief * (0.7f * sx[x] + 0.7f * sy[x]), 0.5f, 1.5f);
      // Cracks: level lines of a jagged noise, broken up by a mask, wider
      // where the mask is strongest.
      const float open = SmoothStep(0.45f, 0.65f, cm[x]);
      const float crack_width = 0.004f + 0.012f * open;
      const float cracks =
          1.0f -
          0.7f * open * SmoothStep(crack_width, 0.0f, std::abs(cr[x] - 0.5f));
      const float tone =
          (0.6f + 0.6f * h[x]) * lambert * cracks * (0.9f + 0.2f * gr[x]);
      c = Scale(c, tone);
      // Sand settles in the hollows.
      const float level = sand_level + 0.1f * (hu[x] - 0.5f);
      const float sandy = SmoothStep(level, level - 0.05f, h[x]);
      c = Lerp(c, Scale(sand, 0.9f + 0.2f * gr[x]), sandy);
      o[x] = Clamp01(c);
    }
  }
  return out;
}

}  // namespace

Texture Sand(uint64_t seed) {
  constexpr double kMpp = 0.004;
  return {MakeSand(seed, kNaturalSize, kMpp, true), static_cast<float>(kMpp)};
}

Texture Rock(uint64_t seed) { return {MakeRock(seed, kNaturalSize), 0.006f}; }

Texture Coral(uint64_t seed) {
  constexpr int kSize = kNaturalSize;
  constexpr double kMpp = 0.004;
  Rng rng(SubSeed(seed, 0x434F52414Cull));
  cv::Mat out = MakeSand(SubSeed(seed, 1), kSize, kMpp, false);
  {
    // Rubble / rock patches between the sand (half resolution is plenty
    // under the colonies).
    const cv::Mat rock = UpsampleWrap(MakeRock(SubSeed(seed, 2), kSize / 2), 2);
    const cv::Mat mix = Noise(SubSeed(seed, 3), kSize, 3, 4);
    for (int y = 0; y < kSize; ++y) {
      const float* m = mix.ptr<float>(y);
      const cv::Vec3f* r = rock.ptr<cv::Vec3f>(y);
      cv::Vec3f* o = out.ptr<cv::Vec3f>(y);
      for (int x = 0; x < kSize; ++x) {
        o[x] = Lerp(o[x], r[x], SmoothStep(0.45f, 0.55f, m[x]));
      }
    }
  }
  // Clump outlines, and the surface detail (brightness) of the three growth
  // forms; branching colonies also have gaps between their branches.
  enum Form { kBoulder = 0, kBrain = 1, kBranching = 2 };
  const cv::Mat outline = Noise(SubSeed(seed, 4), kSize, 32, 2);
  cv::Mat detail[3];
  cv::Mat branch_cover(kSize, kSize, CV_32F);
  {
    const cv::Mat polyps = Noise(SubSeed(seed, 5), kSize, kSize / 2, 1);
    const cv::Mat meander = Noise(SubSeed(seed, 6), kSize, 32, 2);
    const cv::Mat branches = Noise(SubSeed(seed, 7), kSize, 32, 2);
    for (cv::Mat& d : detail) d.create(kSize, kSize, CV_32F);
    for (int y = 0; y < kSize; ++y) {
      const float* po = polyps.ptr<float>(y);
      const float* me = meander.ptr<float>(y);
      const float* br = branches.ptr<float>(y);
      float* boulder = detail[kBoulder].ptr<float>(y);
      float* brain = detail[kBrain].ptr<float>(y);
      float* branching = detail[kBranching].ptr<float>(y);
      float* cover = branch_cover.ptr<float>(y);
      for (int x = 0; x < kSize; ++x) {
        // Knobbly polyps.
        boulder[x] = 0.7f + 0.5f * SmoothStep(0.4f, 0.75f, po[x]);
        // Meandering ridges and valleys: many level lines of a noise.
        brain[x] =
            0.55f + 0.3f * (1.0f + std::sin(2.0f * static_cast<float>(kPi) *
                                            9.0f * me[x]));
        // A tangle of branches (ridges of a noise).
        const float b =
            SmoothStep(0.55f, 0.8f, 1.0f - std::abs(2.0f * br[x] - 1.0f));
        branching[x] = 0.75f + 0.35f * b + 0.15f * po[x];
        cover[x] = 0.25f + 0.75f * b;
      }
    }
  }

  struct Species {
    cv::Vec3f colour;  // BGR reflectance.
    Form form;
  };
  const Species kSpecies[] = {
      {{0.2f, 0.44f, 0.64f}, kBrain},       // Ochre brain coral.
      {{0.42f, 0.22f, 0.4f}, kBranching},   // Purple.
      {{0.26f, 0.46f, 0.32f}, kBoulder},    // Green.
      {{0.44f, 0.4f, 0.66f}, kBoulder},     // Pink.
      {{0.17f, 0.3f, 0.44f}, kBrain},       // Brown.
      {{0.28f, 0.52f, 0.55f}, kBranching},  // Yellow-olive.
      {{0.3f, 0.38f, 0.46f}, kBoulder},     // Tan.
      {{0.36f, 0.5f, 0.3f}, kBranching},    // Teal-green.
  };
  constexpr int kNumSpecies = sizeof(kSpecies) / sizeof(kSpecies[0]);

  // Colonies grow in patches: clump centres scattered around a few sites.
  const int sites = 5 + rng.Below(3);
  const int clumps = 110 + rng.Below(30);
  std::vector<cv::Point2d> site_xy(static_cast<size_t>(sites));
  for (cv::Point2d& p : site_xy) {
    p = {rng.Uniform(0.0, kSize), rng.Uniform(0.0, kSize)};
  }
  for (int i = 0; i < clumps; ++i) {
    const cv::Point2d& site = site_xy[static_cast<size_t>(rng.Below(sites))];
    const double spread = 0.22 / kMpp;
    const double cx = site.x + spread * rng.Gauss();
    const double cy = site.y + spread * rng.Gauss();
    // Many small colonies, a few large heads.
    const double u = rng.Uniform();
    const float radius = static_cast<float>((0.025 + 0.15 * u * u) / kMpp);
    const Species& sp = kSpecies[rng.Below(kNumSpecies)];
    const cv::Vec3f colour =
        Scale(sp.colour, static_cast<float>(rng.Uniform(0.8, 1.12)));
    const float wobble = static_cast<float>(rng.Uniform(0.2, 0.45));
    const int reach = static_cast<int>(std::ceil(radius * 1.8f)) + 1;
    const int icx = static_cast<int>(std::floor(cx));
    const int icy = static_cast<int>(std::floor(cy));
    const float fcx = static_cast<float>(cx - icx);
    const float fcy = static_cast<float>(cy - icy);
    const float inv_radius = 1.0f / radius;
    const cv::Mat& form_detail = detail[sp.form];
    const bool branching = sp.form == kBranching;
    for (int oy = -reach; oy <= reach; ++oy) {
      const int y = Wrap(icy + oy, kSize);
      const float* ol = outline.ptr<float>(y);
      const float* de = form_detail.ptr<float>(y);
      const float* co = branch_cover.ptr<float>(y);
      cv::Vec3f* o = out.ptr<cv::Vec3f>(y);
      const float ddy = static_cast<float>(oy) + 0.5f - fcy;
      for (int ox = -reach; ox <= reach; ++ox) {
        const int x = Wrap(icx + ox, kSize);
        const float ddx = static_cast<float>(ox) + 0.5f - fcx;
        const float r = std::sqrt(ddx * ddx + ddy * ddy) * inv_radius;
        const float edge = 1.0f + wobble * (ol[x] - 0.5f) * 2.0f;
        if (r > edge + 0.4f) continue;
        float inside = SmoothStep(edge, edge - 0.08f, r);
        if (branching) inside *= co[x];  // Gaps show the floor.
        // Contact shadow just outside the colony, darker rim on the dome.
        const float shadow =
            1.0f - 0.3f * SmoothStep(edge + 0.4f, edge, r) * (1.0f - inside);
        const float dome = 1.08f - 0.35f * r * r;
        o[x] = Lerp(Scale(o[x], shadow), Scale(colour, de[x] * dome), inside);
      }
    }
  }
  Clamp01InPlace(&out);
  return {out, static_cast<float>(kMpp)};
}

// --- Water surface -----------------------------------------------------------

namespace {

// One sinusoidal surface wave with a whole number of periods across the tile.
struct Wave {
  int kx, ky;       // Cycles per tile along x and y.
  float amplitude;  // Height, in tile units / (2 pi).
  float phase;
};

// acc[x] += c[x] * s + d[x] * t, blocks of 8 (vectorised at -O2).
void AddMixedRow(float* __restrict acc, const float* __restrict c,
                 const float* __restrict d, float s, float t, int n) {
  int x = 0;
  for (; x + 8 <= n; x += 8) {
    for (int k = 0; k < 8; ++k) acc[x + k] += c[x + k] * s + d[x + k] * t;
  }
  for (; x < n; ++x) acc[x] += c[x] * s + d[x] * t;
}

}  // namespace

Texture SurfaceFromBelow(uint64_t seed) {
  constexpr int kSize = 512;
  constexpr double kMpp = 0.01;
  // A wave height field made of a few dozen plane waves (a whole number of
  // periods per tile, so it is periodic). What the camera sees in each facet
  // depends on its slope (gentle: refracted sky, bright; steep: total
  // internal reflection of the dark pool, dark lines) and curvature (crests
  // focus the light: white-cyan highlights). Slopes and curvature are
  // analytic, from separable sin/cos tables.
  Rng rng(SubSeed(seed, 0x53555246ull));
  const double wind = rng.Uniform(0.0, 2.0 * kPi);
  std::vector<Wave> waves;
  while (waves.size() < 24) {
    const double wavelength =
        std::exp(rng.Uniform(std::log(0.3), std::log(1.5)));
    const double heading = wind + 0.9 * rng.Gauss();
    const double cycles = kSize * kMpp / wavelength;
    const int kx = static_cast<int>(std::lround(cycles * std::cos(heading)));
    const int ky = static_cast<int>(std::lround(cycles * std::sin(heading)));
    if (kx == 0 && ky == 0) continue;
    const double k = std::hypot(kx, ky);
    // Slope amplitude ~ wavelength^0.5: long waves a little steeper.
    const double slope = std::sqrt(wavelength) * (0.6 + 0.8 * rng.Uniform());
    waves.push_back({kx, ky, static_cast<float>(slope / k),
                     static_cast<float>(rng.Uniform(0.0, 2.0 * kPi))});
  }
  const size_t n_waves = waves.size();
  const size_t row = static_cast<size_t>(kSize);
  // Column tables: sin and cos of 2 pi kx x / size, per wave.
  std::vector<float> sin_x(n_waves * row);
  std::vector<float> cos_x(n_waves * row);
  for (size_t w = 0; w < n_waves; ++w) {
    for (int x = 0; x < kSize; ++x) {
      const double a = 2.0 * kPi * waves[w].kx * x / kSize;
      sin_x[w * row + x] = static_cast<float>(std::sin(a));
      cos_x[w * row + x] = static_cast<float>(std::cos(a));
    }
  }
  cv::Mat gx(kSize, kSize, CV_32F, cv::Scalar(0));
  cv::Mat gy(kSize, kSize, CV_32F, cv::Scalar(0));
  cv::Mat lap(kSize, kSize, CV_32F, cv::Scalar(0));
  for (int y = 0; y < kSize; ++y) {
    float* ox = gx.ptr<float>(y);
    float* oy = gy.ptr<float>(y);
    float* ol = lap.ptr<float>(y);
    for (size_t w = 0; w < n_waves; ++w) {
      const Wave& wave = waves[w];
      const double b = 2.0 * kPi * wave.ky * y / kSize + wave.phase;
      const float sb = static_cast<float>(std::sin(b));
      const float cb = static_cast<float>(std::cos(b));
      const float* sa = &sin_x[w * row];
      const float* ca = &cos_x[w * row];
      // h = A sin(a + b): dh/dx = A kx cos(a + b), laplacian = -A k^2 sin.
      // cos(a + b) = ca cb - sa sb, sin(a + b) = sa cb + ca sb.
      const float akx = wave.amplitude * static_cast<float>(wave.kx);
      const float aky = wave.amplitude * static_cast<float>(wave.ky);
      const float ak2 = -wave.amplitude * static_cast<float>(wave.kx * wave.kx +
                                                             wave.ky * wave.ky);
      AddMixedRow(ox, ca, sa, akx * cb, -akx * sb, kSize);
      AddMixedRow(oy, ca, sa, aky * cb, -aky * sb, kSize);
      AddMixedRow(ol, sa, ca, ak2 * cb, ak2 * sb, kSize);
    }
  }
  const cv::Mat broad = Noise(SubSeed(seed, 4), kSize, 2, 3);
  const float slope_norm = 1.0f / (Rms(gx) * Rms(gx) + Rms(gy) * Rms(gy));
  const float curvature_norm = 1.0f / Rms(lap);

  const cv::Vec3f base(0.5f, 0.44f, 0.32f);
  const cv::Vec3f highlight(1.0f, 0.98f, 0.92f);
  const cv::Vec3f dark(0.1f, 0.09f, 0.07f);
  Texture tex{cv::Mat(kSize, kSize, CV_32FC3), static_cast<float>(kMpp)};
  for (int y = 0; y < kSize; ++y) {
    const float* sx = gx.ptr<float>(y);
    const float* sy = gy.ptr<float>(y);
    const float* l = lap.ptr<float>(y);
    const float* br = broad.ptr<float>(y);
    cv::Vec3f* o = tex.colour.ptr<cv::Vec3f>(y);
    for (int x = 0; x < kSize; ++x) {
      const float slope = (sx[x] * sx[x] + sy[x] * sy[x]) * slope_norm;
      const float focus = -l[x] * curvature_norm;
      cv::Vec3f c = Scale(base, 0.75f + 0.5f * br[x]);
      c = Lerp(c, highlight,
               0.3f * SmoothStep(-0.5f, 1.0f, focus) +
                   0.6f * SmoothStep(1.0f, 2.4f, focus));
      c = Lerp(c, dark, 0.85f * SmoothStep(2.1f, 3.2f, slope));
      o[x] = Clamp01(c);
    }
  }
  // Bend the pattern so that the shapes meander like real ripples.
  const cv::Mat wx = Noise(SubSeed(seed, 5), kSize, 4, 2);
  const cv::Mat wy = Noise(SubSeed(seed, 6), kSize, 4, 2);
  tex.colour = Warped(tex.colour, MakeWarp(wx, wy, 60.0f));
  return tex;
}

// --- Caustics ----------------------------------------------------------------

namespace {

// Row length of the working buffers: size rounded up to a multiple of 8.
int PaddedWidth(int size) { return (size + 7) / 8 * 8; }

// Row stride of a doubled layer: each row holds its values twice and then
// some, so that a row shifted by up to size - 1 and read over PaddedWidth
// values (plus one for the bilinear tap) is contiguous.
size_t DoubledStride(int size) {
  return static_cast<size_t>(size) + PaddedWidth(size) + 1;
}

// Copies a size x size CV_32FC1 image into doubled rows (see DoubledStride),
// scaled to the given mean and standard deviation.
std::vector<float> Doubled(const cv::Mat& m, float mean, float std_dev) {
  cv::Scalar m_mean;
  cv::Scalar m_dev;
  cv::meanStdDev(m, m_mean, m_dev);
  const float scale = std_dev / static_cast<float>(std::max(m_dev[0], 1e-6));
  const float offset = mean - static_cast<float>(m_mean[0]) * scale;
  const int n = m.rows;
  const size_t stride = DoubledStride(n);
  std::vector<float> out(stride * n);
  for (int y = 0; y < n; ++y) {
    const float* src = m.ptr<float>(y);
    float* dst = &out[stride * y];
    for (size_t x = 0; x < stride; ++x) dst[x] = src[x % n] * scale + offset;
  }
  return out;
}

// Bilinear taps into one shifted layer for one output row.
struct RowTaps {
  const float* r0;
  const float* r1;
  float w00, w01, w10, w11;
};

constexpr float kInvGlow = 1.0f / 1.4f;    // Glow half-width (std devs).
constexpr float kInvRidge = 1.0f / 0.15f;  // Ridge half-width (std devs).

// One output row of `padded` (a multiple of 8) values. The ridges are the
// zero crossings of a + b and of a - b (two families of curves that cross,
// which gives the caustic network), the glow is a wider halo around them, and
// m modulates the ridges' brightness:
//   out = floor + glow * halo + ridge * ridges * m.
// Blocks of 8 with non-aliasing pointers, so that GCC vectorises it at -O2.
void CausticRow(const RowTaps& a, const RowTaps& b, const RowTaps& m,
                int padded, float floor, float glow, float ridge,
                float* __restrict out) {
  const float* __restrict a0 = a.r0;
  const float* __restrict a1 = a.r1;
  const float* __restrict b0 = b.r0;
  const float* __restrict b1 = b.r1;
  const float* __restrict m0 = m.r0;
  const float* __restrict m1 = m.r1;
  for (int x = 0; x < padded; x += 8) {
    for (int k = 0; k < 8; ++k) {
      const int i = x + k;
      const float va =
          a.w00 * a0[i] + a.w01 * a0[i + 1] + a.w10 * a1[i] + a.w11 * a1[i + 1];
      const float vb =
          b.w00 * b0[i] + b.w01 * b0[i + 1] + b.w10 * b1[i] + b.w11 * b1[i + 1];
      const float vm =
          m.w00 * m0[i] + m.w01 * m0[i + 1] + m.w10 * m1[i] + m.w11 * m1[i + 1];
      // min and max written as arithmetic (no branches: vectorisable).
      const float p = std::abs(va + vb);
      const float q = std::abs(va - vb);
      const float d = 0.5f * (p + q - std::abs(p - q));  // min(p, q)
      const float hg = 1.0f - d * kInvGlow;
      const float hr = 1.0f - d * kInvRidge;
      const float h = 0.5f * (hg + std::abs(hg));  // max(0, hg)
      const float r = 0.5f * (hr + std::abs(hr));
      out[i] = floor + glow * (h * h) + ridge * (r * r * vm);
    }
  }
}

}  // namespace

Caustics::Caustics(uint64_t seed, int size_px, float metres_per_pixel)
    : size_(std::clamp(size_px, 16, 4096)),
      metres_per_pixel_(metres_per_pixel > 0.0f ? metres_per_pixel : 0.01f),
      floor_(0.6f),
      glow_(0.0f),
      ridge_(0.8f),
      row_(static_cast<size_t>(PaddedWidth(size_))),
      out_(size_, size_, CV_32F) {
  Rng rng(SubSeed(seed, 0x43415553ull));
  const double period_m = size_ * static_cast<double>(metres_per_pixel_);
  // Lattice cells of ~0.6 m put the ridges ~0.3-0.6 m apart.
  const int cells =
      std::clamp(static_cast<int>(std::lround(period_m / 0.6)), 1, size_ / 4);
  const int mod_cells = std::max(1, cells / 3);
  const double px_per_m = 1.0 / metres_per_pixel_;
  for (int i = 0; i < 3; ++i) {
    Layer& layer = layers_[i];
    const bool ridge = i < 2;
    const cv::Mat noise =
        Noise(SubSeed(seed, 10 + i), size_, ridge ? cells : mod_cells, 3);
    // Ridge layers: zero mean, a + b and a - b of unit variance. Modulation:
    // mean 1, +/- 0.3.
    layer.values = ridge ? Doubled(noise, 0.0f, std::sqrt(0.5f))
                         : Doubled(noise, 1.0f, 0.3f);
    const double speed_m =
        ridge ? rng.Uniform(0.05, 0.1) : rng.Uniform(0.02, 0.04);
    const double heading =
        (i == 1) ? std::atan2(layers_[0].vy, layers_[0].vx) +
                       rng.Uniform(2.2, 4.1)  // Roughly against layer 0.
                 : rng.Uniform(0.0, 2.0 * kPi);
    layer.vx = speed_m * px_per_m * std::cos(heading);
    layer.vy = speed_m * px_per_m * std::sin(heading);
  }
  // Calibrate the glow weight so that the mean is 1: the pattern is
  // statistically the same at all times, so a few samples suffice.
  double halo_mean = 0.0;
  double ridge_mean = 0.0;
  constexpr double kSampleTimes[] = {0.0, 7.3, 19.1, 42.7};
  constexpr double kSamples = std::size(kSampleTimes);
  for (double t : kSampleTimes) {
    Render(t, 1.0f, 0.0f);
    halo_mean += (cv::mean(out_)[0] - floor_) / kSamples;
    Render(t, 0.0f, ridge_);
    ridge_mean += (cv::mean(out_)[0] - floor_) / kSamples;
  }
  glow_ = halo_mean > 1e-9 ? static_cast<float>(std::max(
                                 0.0, (1.0 - floor_ - ridge_mean) / halo_mean))
                           : 0.0f;
}

const cv::Mat& Caustics::At(double t_seconds) {
  Render(t_seconds, glow_, ridge_);
  return out_;
}

void Caustics::Render(double t_seconds, float glow, float ridge) {
  const int n = size_;
  const int padded = PaddedWidth(n);
  const size_t stride = DoubledStride(n);
  struct Shift {
    int ix, iy;
    float fx, fy;
  };
  Shift shifts[3];
  for (int i = 0; i < 3; ++i) {
    // out(x) = layer(x - v t): the pattern drifts with velocity v.
    const double ox = WrapD(-layers_[i].vx * t_seconds, n);
    const double oy = WrapD(-layers_[i].vy * t_seconds, n);
    const int ix = std::min(n - 1, static_cast<int>(ox));
    const int iy = std::min(n - 1, static_cast<int>(oy));
    shifts[i] = {ix, iy, static_cast<float>(ox - ix),
                 static_cast<float>(oy - iy)};
  }
  float* row_out = row_.data();
  for (int y = 0; y < n; ++y) {
    RowTaps taps[3];
    for (int i = 0; i < 3; ++i) {
      const Shift& s = shifts[i];
      const int y0 = (y + s.iy) % n;
      const int y1 = (y0 + 1) % n;
      const float* base = layers_[i].values.data();
      taps[i] = {base + stride * y0 + s.ix, base + stride * y1 + s.ix,
                 (1 - s.fx) * (1 - s.fy),   s.fx * (1 - s.fy),
                 (1 - s.fx) * s.fy,         s.fx * s.fy};
    }
    CausticRow(taps[0], taps[1], taps[2], padded, floor_, glow, ridge, row_out);
    std::copy(row_out, row_out + n, out_.ptr<float>(y));
  }
}

}  // namespace diverlink::sim
