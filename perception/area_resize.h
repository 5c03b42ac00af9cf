// SPDX-License-Identifier: Apache-2.0
//
// Area-averaging downscale of 8-bit images (OpenCV's INTER_AREA), several
// times faster than cv::resize where the factors are not whole numbers, as
// a 640x480 frame to a 160x128 network input is. cv::resize sums each
// source row across through a table of single samples, then the rows down;
// this sums whole rows down first (contiguous, vectorised), then across the
// few rows that are left. The weights are cv::resize's own, so the result is
// cv::resize's but for float rounding: a pixel whose exact value lies on a
// half may come out one grey level apart.
//
// An AreaResizer keeps its tables and buffers between calls: one per
// stream of images; not safe to use from two threads at once.

#ifndef DIVERLINK_PERCEPTION_AREA_RESIZE_H_
#define DIVERLINK_PERCEPTION_AREA_RESIZE_H_

#include <vector>

#include "opencv2/core.hpp"

namespace diverlink::perception {

class AreaResizer {
 public:
  // dst = cv::resize(src, dst, size, 0, 0, cv::INTER_AREA); `dst` may be
  // `src`. Where cv::resize is already fast, or the image is not 8-bit,
  // this is cv::resize itself: a size not smaller than `src` on both axes,
  // or whole-number factors on both.
  void Resize(const cv::Mat& src, cv::Size size, cv::Mat& dst);

 private:
  // One source sample's share of one destination sample (cv::resize's
  // DecimateAlpha, per axis).
  struct Weight {
    int destination;
    int source;
    float alpha;
  };
  static void Weigh(int source_size, int size, int channels,
                    std::vector<Weight>& weights);
  void Plan(cv::Size source, cv::Size size, int channels);

  cv::Size planned_source_, planned_size_;
  int planned_channels_ = 0;
  // Across, per destination pixel: its first source sample (x * cn), how
  // many source pixels it takes, and their weights (all pixels' in order).
  std::vector<int> first_, taps_;
  std::vector<float> alphas_;
  std::vector<Weight> down_;  // Over rows, sorted by destination row.
  std::vector<float> column_sums_;
};

}  // namespace diverlink::perception

#endif  // DIVERLINK_PERCEPTION_AREA_RESIZE_H_
