// SPDX-License-Identifier: Apache-2.0
//
// Procedural surface textures for the synthetic underwater renderer: pool
// floor and wall tiles, natural sea floors (sand, rock, coral), the water
// surface seen from below, and animated floor caustics.
//
// The renderer ray-casts every pixel to a surface once per camera pose and
// samples these textures with cv::remap(..., cv::BORDER_WRAP), so every
// texture here is TILEABLE (periodic: its left edge continues its right edge
// and its top continues its bottom) and has a known physical scale
// (metres_per_pixel). Colours are the surface's own reflectance in linear-ish
// BGR [0,1], BEFORE any water: absorption, backscatter and the cyan cast are
// the renderer's job. Everything is deterministic: private std::mt19937_64
// generators seeded from `seed` (never cv::theRNG), so the same seed gives
// the same bytes on every run. Each texture takes well under 50 ms to make.
//
// Texture axes: column index = u (metres = (x + 0.5) * metres_per_pixel),
// row index = v. For the pool floor, lane lines run parallel to v (down the
// columns); for the pool wall, v points down the wall (row 0 is the top).
//
// Thread-safety: the free functions share no state and may be called
// concurrently from any number of threads. A Caustics object is not
// thread-safe (At() rewrites an internal buffer): use one per thread, or
// guard it; distinct objects are independent.

#ifndef DIVERLINK_SIM_TEXTURE_H_
#define DIVERLINK_SIM_TEXTURE_H_

#include <cstdint>
#include <vector>

#include "opencv2/core.hpp"

namespace diverlink::sim {

struct Texture {
  cv::Mat colour;          // CV_32FC3, BGR reflectance in [0,1], tileable.
  float metres_per_pixel;  // Physical size of one texel.
};

// Pool floor: near-white square tiles (about tile_m on a side, with a slight
// per-tile brightness variation and ~1 cm darker grout lines) and one dark
// blue-black lane line, 0.25 m wide (whole tile columns when that is within
// 6 cm of 0.25 m, as real pools are tiled), running parallel to the
// texture's vertical axis, in the middle column of tiles. The texture is
// square and lane_spacing_m on a side, so lane lines repeat every
// lane_spacing_m across its columns. Tiles are stretched slightly if tile_m
// does not divide lane_spacing_m, so that a whole number of tiles fits one
// period. Out-of-range arguments are clamped (tile_m to [0.02, 2] m,
// lane_spacing_m to at least 2 * tile_m). The side is a power of two (so
// that halving mip levels stay periodic), 512 px for lane spacings of 1.6-3 m
// (4.9 mm per texel for the defaults), 64 to 1024 px otherwise.
Texture PoolFloor(uint64_t seed, float lane_spacing_m = 2.5f,
                  float tile_m = 0.25f);

// Pool wall: 0.25 m x 0.125 m near-white tiles in running bond (rows offset
// by half a tile), darker horizontal grout, and a double band of dark blue
// tile rows. 2 m x 2 m period, 512 x 512 px.
Texture PoolWall(uint64_t seed);

// Natural sea floors, each clearly different:
//   Sand: pale beige-grey, fine grain and speckles, wind-like ripples with a
//     ~9 cm wavelength; 512 x 512 px at 4 mm (2.05 m period).
//   Rock: darker grey-brown multi-octave relief with cracks, algae tints and
//     sand in the hollows; 512 x 512 px at 6 mm (3.07 m period).
//   Coral: clumps of varied colours (ochre, purple, green, pink, brown) with
//     polyp / groove detail and contact shadows, on a sand/rock mix;
//     512 x 512 px at 4 mm (2.05 m period).
Texture Sand(uint64_t seed);
Texture Rock(uint64_t seed);
Texture Coral(uint64_t seed);

// The water surface seen from below: a rippled pattern of bright white-cyan
// highlights (where wave crests focus the light) and dark wavy marks (steep
// facets, which mirror the dark pool) on a darker blue-grey base, from a sum
// of plane waves 0.3-1.5 m long. The Snell's window brightening is the
// renderer's job. 512 x 512 px at 1 cm (5.12 m period).
Texture SurfaceFromBelow(uint64_t seed);

// Animated floor caustics: a tileable CV_32FC1 brightness multiplier (mean
// ~1.0, within a few percent at any time; bright thin ridges up to ~2.5 in a
// soft glow; dark gaps 0.6), a function of time. Two tileable noise layers a
// and b drift in roughly opposite directions; the ridges are the zero
// crossings of a + b and of a - b, two families of curves that cross into the
// caustic network, and a third, slower layer modulates their brightness.
// At() only shifts (bilinear, wrapping) and combines the precomputed layers,
// so it is cheap: ~0.1 ms for 256 x 256 on one core. The pattern repeats
// every size_px * metres_per_pixel metres in both directions; ridges are
// ~0.3-0.6 m apart and drift at 5-10 cm/s, both set in metres whatever
// metres_per_pixel (as far as the period allows). Same seed and t give the
// same pattern; nearby t give nearby patterns.
class Caustics {
 public:
  // size_px is clamped to [16, 4096]; metres_per_pixel <= 0 means 0.01.
  explicit Caustics(uint64_t seed, int size_px = 256,
                    float metres_per_pixel = 0.01f);

  // The multiplier at time t_seconds, size_px x size_px CV_32FC1. The
  // reference stays valid (and its pixels unchanged) until the next call.
  const cv::Mat& At(double t_seconds);

  float metres_per_pixel() const { return metres_per_pixel_; }
  int size_px() const { return size_; }

 private:
  struct Layer {
    // size_ rows, each repeated so that a wrapped horizontal shift is a
    // contiguous read.
    std::vector<float> values;
    double vx = 0.0;  // Drift in pixels per second.
    double vy = 0.0;
  };

  // Renders time t into out_ with the given glow and ridge weights.
  void Render(double t_seconds, float glow, float ridge);

  int size_;
  float metres_per_pixel_;
  Layer layers_[3];  // Two ridge layers and a brightness modulation.
  float floor_;      // Output far from any ridge (the dark gaps).
  float glow_;       // Weight of the halo around ridges (sets the mean to 1).
  float ridge_;      // Peak height of the sharp ridges above the halo.
  std::vector<float> row_;  // One output row, padded to a multiple of 8.
  cv::Mat out_;
};

// Tileable value noise / fBm: a size_px x size_px CV_32FC1 image in [0,1]
// (rescaled so that its minimum is 0 and its maximum 1), periodic with period
// size_px in both directions. Octave k has random lattice values every
// base_period_px / 2^k pixels, interpolated with a cubic B-spline, and
// amplitude 2^-k; octaves finer than a pixel are skipped. base_period_px must
// divide size_px; if it does not, the nearest lattice that does fit a whole
// number of times is used. Returns an empty Mat if size_px < 1; octaves < 1
// counts as 1.
cv::Mat TileableNoise(uint64_t seed, int size_px, int base_period_px,
                      int octaves);

}  // namespace diverlink::sim

#endif  // DIVERLINK_SIM_TEXTURE_H_
