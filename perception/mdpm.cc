// SPDX-License-Identifier: Apache-2.0

#include "perception/mdpm.h"

#include <algorithm>
#include <cmath>
#include <complex>
#include <limits>
#include <numeric>

#include "absl/strings/str_cat.h"
#include "opencv2/imgproc.hpp"

namespace diverlink::perception {
namespace {

// Removes the least-squares line from `x`, so that slow drifts (a diver
// coming closer, the light changing) do not leak into the band.
void Detrend(std::vector<float>& x) {
  const int n = static_cast<int>(x.size());
  const double mean_t = (n - 1) / 2.0;
  double mean_x = 0;
  for (float v : x) mean_x += v / n;
  double num = 0, den = 0;
  for (int t = 0; t < n; ++t) {
    num += (t - mean_t) * (x[t] - mean_x);
    den += (t - mean_t) * (t - mean_t);
  }
  const double slope = den > 0 ? num / den : 0;
  for (int t = 0; t < n; ++t)
    x[t] = static_cast<float>(x[t] - mean_x - slope * (t - mean_t));
}

// |X[k]| of the unnormalised DFT.
float Amplitude(const std::vector<float>& x, int k) {
  const int n = static_cast<int>(x.size());
  std::complex<double> sum = 0;
  for (int t = 0; t < n; ++t)
    sum += static_cast<double>(x[t]) * std::polar(1.0, -2.0 * M_PI * t * k / n);
  return static_cast<float>(std::abs(sum));
}

constexpr float kNoPath = -std::numeric_limits<float>::infinity();

}  // namespace

absl::StatusOr<HsvRange> FlipperColourPreset(absl::string_view name) {
  // OpenCV 8-bit HSV: hue 0-180, saturation and value 0-255.
  if (name == "black") {
    return HsvRange{cv::Scalar(0, 0, 0), cv::Scalar(180, 255, 70)};
  }
  // Deeper and more saturated than the water around it.
  if (name == "blue") {
    return HsvRange{cv::Scalar(100, 215, 40), cv::Scalar(135, 255, 120)};
  }
  // Yellow turns green-yellow.
  if (name == "yellow") {
    return HsvRange{cv::Scalar(20, 100, 50), cv::Scalar(75, 255, 255)};
  }
  // Paler and brighter than the water.
  if (name == "white") {
    return HsvRange{cv::Scalar(0, 0, 140), cv::Scalar(180, 180, 255)};
  }
  return absl::InvalidArgumentError(
      absl::StrCat("unknown flipper colour \"", name,
                   "\" (known: black, blue, yellow, white)"));
}

absl::Status ValidateMdpmParams(const MdpmParams& p) {
  auto bad = [](absl::string_view what) {
    return absl::InvalidArgumentError(absl::StrCat("mdpm: ", what));
  };
  if (p.window_px < 4 || p.window_px > 256)
    return bad("window_px must be 4-256");
  if (p.slide_frames < 4 || p.slide_frames > 256)
    return bad("slide_frames must be 4-256");
  if (p.pool_size < 1 || p.pool_size > 100)
    return bad("pool_size must be 1-100");
  if (!(p.epsilon > 0 && p.epsilon < 0.5f))
    return bad("epsilon must be in (0, 0.5)");
  if (p.neighbourhood < 0)
    return bad("neighbourhood must be >= 0 (0: all windows)");
  if (!(p.range_low <= p.range_high))
    return bad("range_low must not exceed range_high");
  if (!(p.min_share > 0 && p.min_share <= 1)) {
    return bad("min_share must be in (0, 1]");
  }
  if (!(p.band_low_hz > 0 && p.band_low_hz <= p.band_high_hz)) {
    return bad("the band must be 0 < band_low_hz <= band_high_hz");
  }
  if (!(p.min_departure > 0 && p.min_departure <= 255)) {
    return bad("min_departure must be in (0, 255]");
  }
  if (p.box_spread < 0) return bad("box_spread must be >= 0 (0: off)");
  if (!(p.threshold > 0)) return bad("threshold must be positive");
  return absl::OkStatus();
}

PathSearch::PathSearch(const std::vector<cv::Point2f>& centres, int pool_size,
                       float neighbourhood_px)
    : m_(static_cast<int>(centres.size())), pool_(std::max(1, pool_size)) {
  // Distances of 0 (a window to itself) count as half the smallest spacing
  // between distinct centres.
  float spacing = std::numeric_limits<float>::max();
  for (int a = 0; a < std::min(m_, 64); ++a) {
    for (int b = 0; b < m_; ++b) {
      const float d = static_cast<float>(cv::norm(centres[a] - centres[b]));
      if (d > 0) spacing = std::min(spacing, d);
    }
  }
  const float d0 =
      spacing == std::numeric_limits<float>::max() ? 1.0f : 0.5f * spacing;
  // Incoming transitions per window: (source, log P(target | source)).
  // Every source is normalised by the same constant, the largest sum of
  // 1 / distance over any window's kept targets (an interior window's):
  // near the image's edges the missing neighbours' share leaves the frame.
  // Normalising each source over only the targets it has would make edge
  // and corner windows keep their paths up to twice as likely as interior
  // ones, which pulls trajectories to the borders.
  std::vector<std::vector<std::pair<int, float>>> out(m_);
  float z = 0;
  for (int a = 0; a < m_; ++a) {
    float sum = 0;
    for (int b = 0; b < m_; ++b) {
      const float d = static_cast<float>(cv::norm(centres[a] - centres[b]));
      if (neighbourhood_px > 0 && d > neighbourhood_px + 1e-3f) continue;
      const float w = 1.0f / std::max(d, d0);
      out[a].emplace_back(b, w);
      sum += w;
    }
    z = std::max(z, sum);
  }
  incoming_.assign(m_, {});
  for (int a = 0; a < m_; ++a) {
    for (const auto& [b, w] : out[a]) {
      incoming_[b].push_back({a, std::log(w / z)});
      max_log_transition_ = std::max(max_log_transition_, std::log(w / z));
    }
  }
  // Likeliest sources first: their candidates fill a window's list early,
  // so that the sorted-list cut-off skips most of the others.
  for (std::vector<Incoming>& in : incoming_) {
    std::stable_sort(in.begin(), in.end(),
                     [](const Incoming& a, const Incoming& b) {
                       return a.log_prob > b.log_prob;
                     });
  }
}

float PathSearch::Score(const std::vector<int>& windows,
                        const std::vector<std::vector<float>>& evidence) const {
  float score = std::log(evidence[0][windows[0]]);
  for (size_t t = 1; t < windows.size(); ++t) {
    float log_trans = kNoPath;
    for (const Incoming& in : incoming_[windows[t]]) {
      if (in.source == windows[t - 1]) {
        log_trans = in.log_prob;
        break;
      }
    }
    if (log_trans == kNoPath) return kNoPath;
    score += log_trans + std::log(evidence[t][windows[t]]);
  }
  return score;
}

void PathSearch::Run(const std::vector<std::vector<float>>& evidence,
                     std::vector<ScoredPath>& out,
                     const std::vector<std::vector<int>>& hints) {
  out.clear();
  const int frames = static_cast<int>(evidence.size());
  if (frames == 0 || m_ == 0) return;
  // Exact pruning: the hints are whole paths, so the p-th best of their
  // scores is a lower bound on the p-th best path; a partial path that
  // cannot reach it even with the best evidence and transition in every
  // remaining frame cannot be among the p best. Only distinct paths count:
  // last frame's paths slid by a frame often coincide, and p copies of the
  // best path would set the bound at the best score.
  float bound = kNoPath;
  distinct_hints_.clear();
  for (const std::vector<int>& h : hints) {
    if (static_cast<int>(h.size()) == frames) distinct_hints_.push_back(&h);
  }
  std::sort(distinct_hints_.begin(), distinct_hints_.end(),
            [](const std::vector<int>* a, const std::vector<int>* b) {
              return *a < *b;
            });
  distinct_hints_.erase(
      std::unique(distinct_hints_.begin(), distinct_hints_.end(),
                  [](const std::vector<int>* a, const std::vector<int>* b) {
                    return *a == *b;
                  }),
      distinct_hints_.end());
  hint_scores_.clear();
  for (const std::vector<int>* h : distinct_hints_)
    hint_scores_.push_back(Score(*h, evidence));
  if (static_cast<int>(hint_scores_.size()) >= pool_) {
    std::nth_element(hint_scores_.begin(), hint_scores_.begin() + (pool_ - 1),
                     hint_scores_.end(), std::greater<float>());
    bound = hint_scores_[pool_ - 1];
  }
  // reach_[t]: the most a partial path ending at frame t can still gain.
  reach_.assign(frames, 0.0f);
  for (int t = frames - 2; t >= 0; --t) {
    float best = 0;
    for (float e : evidence[t + 1]) best = std::max(best, e);
    reach_[t] = reach_[t + 1] + std::log(best) + max_log_transition_;
  }
  // Evidence mostly takes two values (in range or not): the last logarithm
  // is kept rather than taken again for each of the T x M entries.
  float last_e = -1, last_log = 0;
  auto log_of = [&](float e) {
    if (e != last_e) {
      last_e = e;
      last_log = std::log(e);
    }
    return last_log;
  };
  // A small slack keeps float rounding from pruning a path the bound ties.
  auto hopeless = [&](float score, int t) {
    return score + reach_[t] < bound - 1e-3f;
  };
  const size_t stride = static_cast<size_t>(m_) * pool_;
  entries_.resize(stride * frames);
  counts_.assign(static_cast<size_t>(m_) * frames, 0);
  auto list = [&](int t, int w) {
    return &entries_[t * stride + static_cast<size_t>(w) * pool_];
  };
  for (int w = 0; w < m_; ++w) {
    const float s0 = log_of(evidence[0][w]);
    if (hopeless(s0, 0)) continue;
    *list(0, w) = {s0, -1, -1};
    counts_[w] = 1;
  }
  for (int t = 1; t < frames; ++t) {
    for (int w = 0; w < m_; ++w) {
      Entry* mine = list(t, w);
      uint8_t& n = counts_[static_cast<size_t>(t) * m_ + w];
      const float le = log_of(evidence[t][w]);
      for (const Incoming& in : incoming_[w]) {
        const Entry* prev = list(t - 1, in.source);
        const int prev_n = counts_[static_cast<size_t>(t - 1) * m_ + in.source];
        for (int r = 0; r < prev_n; ++r) {
          const float s = prev[r].score + in.log_prob + le;
          // The source's list is sorted: once one is too low, all are.
          if ((n == pool_ && s <= mine[n - 1].score) || hopeless(s, t)) break;
          // Insertion into the sorted list, dropping the worst when full.
          int i = n == pool_ ? n - 1 : n++;
          while (i > 0 && mine[i - 1].score < s) {
            mine[i] = mine[i - 1];
            --i;
          }
          mine[i] = {s, static_cast<int16_t>(in.source),
                     static_cast<int16_t>(r)};
        }
      }
    }
  }
  // The global p best over all end windows.
  ends_.clear();
  for (int w = 0; w < m_; ++w) {
    const Entry* l = list(frames - 1, w);
    const int n = counts_[static_cast<size_t>(frames - 1) * m_ + w];
    for (int r = 0; r < n; ++r) ends_.push_back({l[r].score, w, r});
  }
  const size_t keep = std::min<size_t>(pool_, ends_.size());
  std::partial_sort(ends_.begin(), ends_.begin() + keep, ends_.end(),
                    [](const EndEntry& a, const EndEntry& b) {
                      return a.score != b.score ? a.score > b.score
                                                : a.window < b.window;
                    });
  for (size_t i = 0; i < keep; ++i) {
    ScoredPath path{std::vector<int>(frames), ends_[i].score};
    int w = ends_[i].window, r = ends_[i].rank;
    for (int t = frames - 1; t >= 0; --t) {
      path.windows[t] = w;
      const Entry& e = list(t, w)[r];
      w = e.prev_window;
      r = e.prev_rank;
    }
    out.push_back(std::move(path));
  }
}

std::vector<ScoredPath> BestPaths(
    const std::vector<std::vector<float>>& evidence,
    const std::vector<cv::Point2f>& centres, int pool_size,
    float neighbourhood_px) {
  std::vector<ScoredPath> out;
  if (pool_size < 1) return out;
  PathSearch search(centres, pool_size, neighbourhood_px);
  search.Run(evidence, out, {});
  return out;
}

std::vector<int> BandBins(int slide_frames, double fps, float low_hz,
                          float high_hz) {
  // A bin on the band's edge stays in it although the frame rate, measured
  // from rounded timestamps, is a hair off: the tolerance is a hundredth of
  // the bin spacing.
  const double tolerance = 0.01 * fps / slide_frames;
  std::vector<int> bins;
  for (int k = 1; k <= slide_frames / 2; ++k) {
    const double f = k * fps / slide_frames;
    if (f >= low_hz - tolerance && f <= high_hz + tolerance) bins.push_back(k);
  }
  return bins;
}

MdpmTracker::MdpmTracker(const MdpmParams& params) : params_(params) {}

void MdpmTracker::Reset() {
  values_.clear();
  running_.clear();
  times_.clear();
  paths_.clear();
}

void MdpmTracker::Configure(cv::Size frame) {
  frame_size_ = frame;
  // Scaled by the larger of the two sides' ratios to 640x480, so that no
  // frame shape makes more windows than 640x480 does: at most (640 / 4) x
  // (480 / 4) = 19,200 for the smallest window_px, which Entry's 16-bit
  // window index holds (a 160x4096 frame scaled by its width alone made
  // 40,960, whose indices wrapped).
  const double scale = std::max(frame.width / 640.0, frame.height / 480.0);
  window_ =
      std::max(4, static_cast<int>(std::lround(params_.window_px * scale)));
  grid_ = cv::Size(std::max(1, frame.width / window_),
                   std::max(1, frame.height / window_));
  centres_.clear();
  const cv::Point2f origin((frame.width - grid_.width * window_) * 0.5f,
                           (frame.height - grid_.height * window_) * 0.5f);
  for (int gy = 0; gy < grid_.height; ++gy) {
    for (int gx = 0; gx < grid_.width; ++gx) {
      centres_.emplace_back(origin.x + (gx + 0.5f) * window_,
                            origin.y + (gy + 0.5f) * window_);
    }
  }
  // Gaussian weights inside a window (sigma a third of its side), summing
  // to one along each axis.
  cell_ = window_ >= 8 ? window_ / 2 : window_;
  weights_.assign(cell_, 0);
  const float sigma = cell_ / 3.0f, mid = (cell_ - 1) * 0.5f;
  float sum = 0;
  for (int i = 0; i < cell_; ++i) {
    weights_[i] = std::exp(-0.5f * (i - mid) * (i - mid) / (sigma * sigma));
    sum += weights_[i];
  }
  for (float& w : weights_) w /= sum;
  search_.reset();
  Reset();
}

void MdpmTracker::WindowValues(const cv::Mat& bgr, std::vector<float>& out) {
  // The grid's area, averaged down to `cell_` pixels a window: a window's
  // Gaussian-weighted mean hardly changes, and colour conversion and
  // weighting get four times cheaper.
  const cv::Rect area((frame_size_.width - grid_.width * window_) / 2,
                      (frame_size_.height - grid_.height * window_) / 2,
                      grid_.width * window_, grid_.height * window_);
  cv::resize(bgr(area), small_,
             cv::Size(grid_.width * cell_, grid_.height * cell_), 0, 0,
             cv::INTER_AREA);
  const cv::Mat* source;
  if (params_.colour) {
    cv::cvtColor(small_, hsv_, cv::COLOR_BGR2HSV);
    cv::inRange(hsv_, params_.colour->low, params_.colour->high, mask_);
    source = &mask_;  // 0 or 255: its weighted mean is the share times 255.
  } else {
    cv::cvtColor(small_, gray_, cv::COLOR_BGR2GRAY);
    source = &gray_;
  }
  out.assign(static_cast<size_t>(grid_.area()), 0.0f);
  for (int gy = 0; gy < grid_.height; ++gy) {
    for (int dy = 0; dy < cell_; ++dy) {
      const uint8_t* row = source->ptr<uint8_t>(gy * cell_ + dy);
      const float wy = weights_[dy];
      float* values = &out[gy * grid_.width];
      for (int gx = 0; gx < grid_.width; ++gx) {
        const uint8_t* px = row + gx * cell_;
        float s = 0;
        for (int dx = 0; dx < cell_; ++dx) s += weights_[dx] * px[dx];
        values[gx] += wy * s;
      }
    }
  }
}

std::optional<MdpmDetection> MdpmTracker::Process(const cv::Mat& bgr,
                                                  absl::Time time) {
  if (bgr.empty() || bgr.type() != CV_8UC3) return std::nullopt;
  if (bgr.size() != frame_size_) Configure(bgr.size());
  // A frame narrower or lower than one window has no window to watch
  // (found by fuzz_request: a 200x2 frame read past its last row).
  if (grid_.width * window_ > bgr.cols || grid_.height * window_ > bgr.rows)
    return std::nullopt;
  std::vector<float> values;
  WindowValues(bgr, values);
  if (params_.relative) {
    // Each value becomes its departure from the window's running mean
    // over the frames before it (exponential, about T frames long). The
    // mean is causal so that a frame's departures, hence its evidence,
    // never change while it stays in the slide: last frame's paths remain
    // tight bounds for the search.
    if (running_.size() != values.size()) running_ = values;
    const float alpha = 2.0f / (params_.slide_frames + 1);
    for (size_t w = 0; w < values.size(); ++w) {
      const float departure = values[w] - running_[w];
      running_[w] += alpha * departure;
      values[w] = departure;
    }
  }
  values_.push_back(std::move(values));
  times_.push_back(time);
  const int slide = params_.slide_frames;
  while (static_cast<int>(values_.size()) > slide) {
    values_.pop_front();
    times_.pop_front();
  }
  if (static_cast<int>(values_.size()) < slide) return std::nullopt;
  const double span = absl::ToDoubleSeconds(times_.back() - times_.front());
  if (span <= 0) return std::nullopt;
  const double fps = (slide - 1) / span;
  const std::vector<int> bins =
      BandBins(slide, fps, params_.band_low_hz, params_.band_high_hz);
  if (bins.empty()) return std::nullopt;  // The frame rate cannot see the band.

  const float in = 1.0f - params_.epsilon, out = params_.epsilon;
  const float low =
      params_.colour ? params_.min_share * 255.0f : params_.range_low;
  const float high = params_.colour ? 255.0f : params_.range_high;
  const size_t m = values_.back().size();
  std::vector<std::vector<float>> evidence(slide);
  for (int t = 0; t < slide; ++t) {
    evidence[t].resize(m);
    for (size_t w = 0; w < m; ++w) {
      const float v = values_[t][w];
      const bool in_range = params_.relative
                                ? std::abs(v) >= params_.min_departure
                                : v >= low && v <= high;
      evidence[t][w] = in_range ? in : out;
    }
  }
  const float radius =
      params_.neighbourhood == 0 ? 0.0f : params_.neighbourhood * window_;
  if (!search_) {
    search_ = std::make_unique<PathSearch>(centres_, params_.pool_size, radius);
  }
  // Last frame's paths, slid by one frame and ending in the new one where
  // they were or in an adjacent in-range window (relative evidence moves
  // from window to window with the fins), are whole paths of this slide:
  // they bound the search.
  hints_.clear();
  const std::vector<float>& newest = evidence[slide - 1];
  for (const ScoredPath& old : paths_) {
    std::vector<int> h(old.windows.begin() + 1, old.windows.end());
    int end = old.windows.back();
    if (newest[end] != in) {
      const int x = end % grid_.width, y = end / grid_.width;
      for (int n = 0; n < 9; ++n) {
        const int nx = x + n % 3 - 1, ny = y + n / 3 - 1;
        if (nx < 0 || ny < 0 || nx >= grid_.width || ny >= grid_.height)
          continue;
        if (newest[ny * grid_.width + nx] == in) {
          end = ny * grid_.width + nx;
          break;
        }
      }
    }
    h.push_back(end);
    hints_.push_back(std::move(h));
  }
  search_->Run(evidence, paths_, hints_);
  const std::vector<ScoredPath>& paths = paths_;

  MdpmDetection best;
  best.bin_hz = static_cast<float>(fps / slide);
  std::vector<float> x(slide), detrended;
  for (const ScoredPath& path : paths) {
    for (int t = 0; t < slide; ++t) x[t] = values_[t][path.windows[t]];
    detrended = x;
    Detrend(detrended);
    for (int k : bins) {
      const float amplitude = Amplitude(detrended, k);
      if (amplitude > best.score) {
        best.score = amplitude;
        best.frequency_hz = static_cast<float>(k * fps / slide);
        best.windows = path.windows;
        best.values = x;
      }
    }
  }
  if (best.score <= params_.threshold) return std::nullopt;

  detrended = best.values;
  Detrend(detrended);
  for (int k = 0; k <= slide / 2; ++k)
    best.spectrum.push_back(Amplitude(detrended, k));
  // The box: the trajectory's windows without those far from its median.
  std::vector<float> xs, ys;
  for (int w : best.windows) {
    xs.push_back(centres_[w].x);
    ys.push_back(centres_[w].y);
  }
  auto median = [](std::vector<float> v) {
    std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
    return v[v.size() / 2];
  };
  const cv::Point2f mid(median(xs), median(ys));
  const int half = window_ / 2;
  cv::Rect box;
  for (int w : best.windows) {
    if (cv::norm(centres_[w] - mid) > 2.0 * window_) continue;
    const cv::Rect r(static_cast<int>(centres_[w].x) - half,
                     static_cast<int>(centres_[w].y) - half, window_, window_);
    box = box.area() == 0 ? r : (box | r);
  }
  if (params_.box_spread > 0) {
    // The newest frame's in-range windows connected (8-neighbourhood) to
    // the trajectory's newest window, within box_spread windows of it.
    const int gw = grid_.width, start = best.windows.back();
    const int sx = start % gw, sy = start / gw;
    std::vector<int> todo;
    std::vector<uint8_t> seen(m, 0);
    if (evidence[slide - 1][start] == in) {
      todo.push_back(start);
      seen[start] = 1;
    }
    while (!todo.empty()) {
      const int w = todo.back();
      todo.pop_back();
      const int wx = w % gw, wy = w / gw;
      box |= cv::Rect(static_cast<int>(centres_[w].x) - half,
                      static_cast<int>(centres_[w].y) - half, window_, window_);
      for (int ny = wy - 1; ny <= wy + 1; ++ny) {
        for (int nx = wx - 1; nx <= wx + 1; ++nx) {
          if (nx < 0 || ny < 0 || nx >= gw || ny >= grid_.height) continue;
          if (std::abs(nx - sx) > params_.box_spread ||
              std::abs(ny - sy) > params_.box_spread) {
            continue;
          }
          const int n = ny * gw + nx;
          if (seen[n] || evidence[slide - 1][n] != in) continue;
          seen[n] = 1;
          todo.push_back(n);
        }
      }
    }
  }
  best.box = box & cv::Rect(0, 0, frame_size_.width, frame_size_.height);
  best.confidence = best.score / (best.score + params_.threshold);
  return best;
}

}  // namespace diverlink::perception
