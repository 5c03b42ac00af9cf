// SPDX-License-Identifier: Apache-2.0
//
// The Mixed Domain Periodic Motion (MDPM) diver tracker (Islam, Ho and
// Sattar; ../shared/seed, section "MDPM Tracker" and Appendix II): it finds a
// diver by the 1-2 Hz flutter of the fins.
//
// Each frame is cut into a grid of windows; a window's value is its
// Gaussian-weighted mean intensity (or the share of its pixels inside a
// flipper colour range, times 255). An HMM whose hidden state is "the
// window that holds the flippers" gives each window evidence 1 - eps when its
// value lies in the range R and eps otherwise, and moves between windows
// with probability proportional to 1 / distance between their centres. A
// p-best Viterbi keeps the p most likely window sequences over the last T
// frames; the DFT of each sequence's T values is scored by its largest
// amplitude in the 1-2 Hz band (bins from the real frame rate), and the
// best sequence is a detection when its score exceeds delta.
//
// Two documented departures from the paper, off by default (MdpmParams):
// relative evidence (a window is in range when its value departs from its
// own running mean, rather than when it lies in a fixed range R),
// and a box spread over the newest frame's in-range windows around the
// trajectory's end. docs/mdpm.md has the validation numbers behind them.
//
// Score scale: |X[k]| of the unnormalised DFT of the T values (0-255) after
// removing their least-squares line (so that slow drifts, such as a diver
// coming closer or the light changing, do not leak into the band).
// A sinusoid of amplitude A grey levels gives A * T / 2 at its bin, so the
// default delta = 75 with T = 15 is a 10-level flutter. The colour
// feature's values are shares x 255 on the same scale: a fin filling and
// leaving a window swings them through the whole 0-255, so the same delta
// is a far smaller flutter in share than in grey levels. With relative
// evidence the values are departures from each window's running mean, on
// the same scale.
//
// An MdpmTracker keeps the last T frames of window values; it is not
// thread-safe (one per session).

#ifndef DIVERLINK_PERCEPTION_MDPM_H_
#define DIVERLINK_PERCEPTION_MDPM_H_

#include <array>
#include <cstdint>
#include <deque>
#include <limits>
#include <memory>
#include <optional>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/time/time.h"
#include "opencv2/core.hpp"

namespace diverlink::perception {

// A colour range in OpenCV 8-bit HSV (hue 0-180).
struct HsvRange {
  cv::Scalar low;
  cv::Scalar high;
};

// Flipper colour presets: "black", "blue", "yellow", "white", as fins look
// under water, where colours shift towards blue-green and lose saturation
// (set from physics and the sim's train/val renders, not from real or test
// frames). Blue fins in blue water and white fins in bright water overlap
// the water's own colour; the presets separate them by saturation and
// brightness as far as a fixed range can.
absl::StatusOr<HsvRange> FlipperColourPreset(absl::string_view name);

struct MdpmParams {
  // Window side in pixels at 640x480 (30, as in the paper); scaled with
  // the frame by the larger of width / 640 and height / 480.
  int window_px = 30;
  // Slide size T: frames per trajectory.
  int slide_frames = 15;
  // Pool size p: trajectories kept and inspected.
  int pool_size = 10;
  // Evidence P(e | G = w): 1 - epsilon in range, epsilon otherwise.
  float epsilon = 0.1f;
  // Transitions to windows farther than this many windows (centre to
  // centre) are cut; 0 keeps all (O(M^2) per frame).
  int neighbourhood = 3;
  // Window values and the range R of the evidence: the mean intensity
  // (0-255) in [range_low, range_high]; or, with `colour` set, the share
  // of the window's pixels inside that colour range, times 255, at least
  // min_share * 255.
  float range_low = 0.0f;
  float range_high = 70.0f;
  std::optional<HsvRange> colour;
  float min_share = 0.2f;
  // Relative evidence: instead of the absolute range R, a window is in
  // range when its value departs from its own running mean (exponential,
  // weight 2 / (T + 1), over the frames before) by at least
  // `min_departure` (on the value's 0-255 scale, either way), and
  // trajectories are scored on those departures. Water that merely looks
  // like the fins (dark reef water for black fins, a bright floor for
  // white ones) stays put and never departs; a fin sweeping through a
  // window does, at the kick frequency. Scoring departures rather than
  // values keeps a path that hops between windows of different background
  // levels from faking a flutter.
  bool relative = false;
  float min_departure = 3.0f;
  // The swimming band and the detection threshold delta (see the header).
  float band_low_hz = 1.0f;
  float band_high_hz = 2.0f;
  float threshold = 75.0f;
  // The box: the trajectory keeps to the one or two windows a fin sweeps
  // through, often at an edge of the diver's visible extent, which grows
  // and shrinks as the fins kick. With box_spread > 0 the box also takes the
  // newest frame's in-range windows connected to the trajectory's newest window
  // (8-neighbourhood), at most box_spread windows from it: the fins' (and the
  // legs') extent now. 0: the trajectory's windows only (the paper's).
  int box_spread = 0;
};

// INVALID_ARGUMENT naming the first bad field.
absl::Status ValidateMdpmParams(const MdpmParams& params);

struct MdpmDetection {
  // Pixels: the trajectory's windows, outliers dropped (and with
  // box_spread, the newest frame's in-range windows around its end).
  cv::Rect box;
  float score = 0;         // Best band amplitude (see the header).
  float confidence = 0;    // score / (score + threshold), in (0, 1).
  float frequency_hz = 0;  // The band bin of the best amplitude.
  // The trajectory: one window index per frame of the slide, oldest first,
  // and its values (with relative evidence, departures from each window's
  // running mean).
  std::vector<int> windows;
  std::vector<float> values;
  // The amplitude spectrum |X[k]| of the detrended values, k = 0 .. T/2,
  // and the bins' spacing.
  std::vector<float> spectrum;
  float bin_hz = 0;
};

// One p-best Viterbi result: a window sequence and its log-probability.
struct ScoredPath {
  std::vector<int> windows;
  float log_prob;
};

// The p most likely window sequences given per-frame evidence
// (`evidence[t][w]`, probabilities) and window centres, under MDPM's
// transition model, sorted best first (equal scores in no set order).
// Transitions longer than `neighbourhood_px` are cut (0: none); all are
// normalised by one constant, the largest sum of 1 / distance over any
// window's targets, so that windows at the image's edges are not favoured.
// Exposed for tests against brute force.
std::vector<ScoredPath> BestPaths(
    const std::vector<std::vector<float>>& evidence,
    const std::vector<cv::Point2f>& centres, int pool_size,
    float neighbourhood_px);

// The DFT bins k (1 <= k <= T/2) whose frequency k * fps / T lies in
// [low_hz, high_hz], give or take a hundredth of the bin spacing.
std::vector<int> BandBins(int slide_frames, double fps, float low_hz,
                          float high_hz);

// The p-best Viterbi of BestPaths with its transitions and tables kept, so
// that a tracker searches every frame without recomputing or allocating.
class PathSearch {
 public:
  PathSearch(const std::vector<cv::Point2f>& centres, int pool_size,
             float neighbourhood_px);

  // The p best paths for `evidence` into `out`. `hints` are whole paths
  // (e.g. the last frame's, slid by one) that only speed the search up: the
  // result is the same with or without them.
  void Run(const std::vector<std::vector<float>>& evidence,
           std::vector<ScoredPath>& out,
           const std::vector<std::vector<int>>& hints);

  // The log-probability of a whole path (-infinity if it uses a cut
  // transition).
  float Score(const std::vector<int>& windows,
              const std::vector<std::vector<float>>& evidence) const;

 private:
  struct Incoming {
    int source;
    float log_prob;
  };
  struct Entry {
    float score;
    int16_t prev_window;
    int16_t prev_rank;
  };
  struct EndEntry {
    float score;
    int window, rank;
  };
  int m_;
  int pool_;
  std::vector<std::vector<Incoming>> incoming_;
  std::vector<Entry> entries_;   // [t][window][rank]
  std::vector<uint8_t> counts_;  // [t][window]
  std::vector<EndEntry> ends_;
  float max_log_transition_ = -std::numeric_limits<float>::infinity();
  std::vector<const std::vector<int>*> distinct_hints_;
  std::vector<float> hint_scores_;
  std::vector<float> reach_;
};

class MdpmTracker {
 public:
  // `params` must pass ValidateMdpmParams.
  explicit MdpmTracker(const MdpmParams& params);

  // Feeds one BGR8 frame captured at `time` (non-decreasing). Returns a
  // detection when the last T frames hold one; nothing while bootstrapping
  // (fewer than T frames) or when the frame size changed (the slide
  // restarts).
  std::optional<MdpmDetection> Process(const cv::Mat& bgr, absl::Time time);

  // Forgets the slide (e.g. after a reconnect with a gap).
  void Reset();

  const MdpmParams& params() const { return params_; }
  cv::Size grid() const { return grid_; }

 private:
  void Configure(cv::Size frame);
  void WindowValues(const cv::Mat& bgr, std::vector<float>& out);

  MdpmParams params_;
  cv::Size frame_size_;
  cv::Size grid_;
  int window_ = 0;
  std::vector<cv::Point2f> centres_;
  int cell_ = 0;                // Pixels a window is averaged down to.
  std::vector<float> weights_;  // Gaussian weights across a cell.
  std::unique_ptr<PathSearch> search_;
  std::vector<ScoredPath> paths_;
  std::vector<std::vector<int>> hints_;
  // Per frame of the slide: window values and capture time.
  std::deque<std::vector<float>> values_;
  std::deque<absl::Time> times_;
  // With relative evidence, values_ holds departures, and this each
  // window's running mean.
  std::vector<float> running_;
  // Scratch.
  cv::Mat small_, gray_, hsv_, mask_;
};

}  // namespace diverlink::perception

#endif  // DIVERLINK_PERCEPTION_MDPM_H_
