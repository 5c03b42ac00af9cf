// SPDX-License-Identifier: Apache-2.0
#include "perception/area_resize.h"

#include <algorithm>
#include <cmath>

#include "opencv2/imgproc.hpp"

namespace diverlink::perception {
namespace {

bool WholeFactor(int source_size, int size) { return source_size % size == 0; }

// One destination row from its summed source row: each pixel's taps are
// contiguous pixels of `sums`, so the channel count is known at compile
// time for the common images and the loop is a few multiply-adds.
template <int kChannels>
void Across(const float* __restrict sums, const std::vector<int>& first,
            const std::vector<int>& taps, const std::vector<float>& alphas,
            int channels, uchar* __restrict out) {
  const int cn = kChannels > 0 ? kChannels : channels;
  const float* alpha = alphas.data();
  for (size_t x = 0; x < first.size(); ++x) {
    const float* in = sums + first[x];
    const int n = taps[x];
    for (int c = 0; c < cn; ++c) {
      float value = 0;
      for (int k = 0; k < n; ++k) value += alpha[k] * in[k * cn + c];
      out[c] = cv::saturate_cast<uchar>(value);
    }
    alpha += n;
    out += cn;
  }
}

}  // namespace

// cv::resize's computeResizeAreaTab (modules/imgproc/src/resize.cpp): which
// source samples make up each destination sample, and with what weight.
void AreaResizer::Weigh(int source_size, int size, int channels,
                        std::vector<Weight>& weights) {
  const double scale = static_cast<double>(source_size) / size;
  weights.clear();
  for (int d = 0; d < size; ++d) {
    const double from = d * scale;
    const double to = from + scale;
    const double cell = std::min(scale, source_size - from);
    int first = static_cast<int>(std::ceil(from));
    const int last =
        std::min(static_cast<int>(std::floor(to)), source_size - 1);
    first = std::min(first, last);
    if (first - from > 1e-3) {
      weights.push_back({d * channels, (first - 1) * channels,
                         static_cast<float>((first - from) / cell)});
    }
    for (int s = first; s < last; ++s) {
      weights.push_back(
          {d * channels, s * channels, static_cast<float>(1.0 / cell)});
    }
    if (to - last > 1e-3) {
      weights.push_back({d * channels, last * channels,
                         static_cast<float>(
                             std::min(std::min(to - last, 1.0), cell) / cell)});
    }
  }
}

void AreaResizer::Plan(cv::Size source, cv::Size size, int channels) {
  if (source == planned_source_ && size == planned_size_ &&
      channels == planned_channels_) {
    return;
  }
  std::vector<Weight> across;
  Weigh(source.width, size.width, channels, across);
  first_.clear();
  taps_.clear();
  alphas_.clear();
  for (size_t i = 0; i < across.size(); ++i) {
    if (i == 0 || across[i].destination != across[i - 1].destination) {
      first_.push_back(across[i].source);
      taps_.push_back(0);
    }
    ++taps_.back();
    alphas_.push_back(across[i].alpha);
  }
  Weigh(source.height, size.height, 1, down_);
  column_sums_.resize(static_cast<size_t>(source.width) * channels);
  planned_source_ = source;
  planned_size_ = size;
  planned_channels_ = channels;
}

void AreaResizer::Resize(const cv::Mat& src, cv::Size size, cv::Mat& dst) {
  const bool shrinks = size.width <= src.cols && size.height <= src.rows &&
                       size.area() < src.size().area();
  if (src.depth() != CV_8U || size.empty() || !shrinks ||
      (WholeFactor(src.cols, size.width) &&
       WholeFactor(src.rows, size.height))) {
    cv::resize(src, dst, size, 0, 0, cv::INTER_AREA);
    return;
  }
  if (src.datastart == dst.datastart) {  // dst.create would free src.
    const cv::Mat copy = src.clone();
    Resize(copy, size, dst);
    return;
  }
  const int channels = src.channels();
  Plan(src.size(), size, channels);
  dst.create(size, src.type());
  const int samples = src.cols * channels;
  float* __restrict sums = column_sums_.data();
  auto weight = down_.begin();
  for (int y = 0; y < size.height; ++y) {
    // Down: this destination row's source rows, weighted, summed per sample.
    bool started = false;
    for (; weight != down_.end() && weight->destination == y; ++weight) {
      const uchar* __restrict in = src.ptr<uchar>(weight->source);
      const float alpha = weight->alpha;
      if (started) {
        for (int i = 0; i < samples; ++i) sums[i] += alpha * in[i];
      } else {
        for (int i = 0; i < samples; ++i) sums[i] = alpha * in[i];
        started = true;
      }
    }
    uchar* out = dst.ptr<uchar>(y);
    switch (channels) {
      case 1:
        Across<1>(sums, first_, taps_, alphas_, channels, out);
        break;
      case 3:
        Across<3>(sums, first_, taps_, alphas_, channels, out);
        break;
      default:
        Across<0>(sums, first_, taps_, alphas_, channels, out);
        break;
    }
  }
}

}  // namespace diverlink::perception
