// SPDX-License-Identifier: Apache-2.0
//
// A Kalman-filter box tracker: it turns a detector's per-frame boxes into
// tracks with a stable id and a smoothed box, which is what the pilot
// follows. Each track filters its four box edges under a constant-velocity
// model (8-D state: x_min, y_min, x_max, y_max and their velocities), with
// the frame timestamps as the clock, so irregular frame rates predict the
// right distance. Detections join tracks of their own class by IoU with the
// predicted box (greedy, highest IoU first); a track with no detection
// coasts on its prediction for a bounded time and keeps its id if it is
// seen again within it (re-acquisition), and is dropped after it.
//
// A BoxTracker is not thread-safe: one per session (one video stream).

#ifndef DIVERLINK_PERCEPTION_BOX_TRACKER_H_
#define DIVERLINK_PERCEPTION_BOX_TRACKER_H_

#include <cstdint>
#include <optional>
#include <vector>

#include "Eigen/Core"
#include "absl/status/status.h"
#include "absl/time/time.h"
#include "opencv2/core.hpp"
#include "perception/diver_detector.h"

namespace diverlink::perception {

// Noises are in box sizes, a box's size being sqrt(width * height) in
// pixels of the track's own (predicted) box: a detector's jitter and a
// diver's apparent motion both scale with how large the diver looks,
// whatever the camera's resolution. Never the detection's size: that would
// trust a kick's small boxes more than its large ones and shrink the track.
struct BoxTrackerParams {
  // Process noise: how fast an edge's velocity may wander, in box sizes
  // per second per sqrt(second) (continuous white-noise acceleration, so
  // that one long gap and several short ones predict alike).
  float process_noise = 0.2f;
  // Measurement noise: the standard deviation of a detected edge, in box
  // sizes. A swimming diver's kicking fins move the detected box's edges by
  // a large share of its size from frame to frame; at 0.05 the filter took
  // that for velocity and its coasting boxes collapsed between detections
  // (the pilot's closed loop, docs/pilot.md).
  float measurement_noise = 0.15f;
  // The standard deviation of a new track's edge velocities (which start at
  // 0), in box sizes per second.
  float initial_velocity_noise = 0.5f;
  // A detection joins a track only when its IoU with the track's predicted
  // box is above this; in [0, 1).
  float iou_gate = 0.2f;
  // A track with no detection coasts for up to this long after its last
  // one and is dropped after it. It also bounds the filter's step: a gap
  // between frames longer than this drops every track, so no prediction
  // reaches further. In [0, 60 s].
  absl::Duration max_coast = absl::Seconds(1);
  // Detections a track needs, on consecutive frames, before it is
  // confirmed: reported, given an id and allowed to coast. A track that
  // misses a frame before then is dropped. In [1, 100].
  int min_hits = 3;
  // The least confidence of a detection that starts a track. Weaker
  // detections still continue tracks. In [0, 1].
  float min_start_confidence = 0.3f;
  // Tracks (confirmed or not) kept at once; detections beyond it start
  // none. In [1, 1000].
  int max_tracks = 16;
};

// INVALID_ARGUMENT naming the first bad field.
absl::Status ValidateBoxTrackerParams(const BoxTrackerParams& params);

struct Track {
  // 1, 2, ... in order of confirmation, never reused within a tracker's
  // life (Reset included); 0 is for "untracked" in the API.
  uint32_t id = 0;
  // Filtered (or, when coasting, predicted) and clipped to the image.
  cv::Rect2f box;
  ObjectClass object_class = ObjectClass::kDiver;
  // The last detection's confidence; while coasting it falls linearly to 0
  // at max_coast after that detection.
  float confidence = 0;
  // True when no detection joined the track this frame.
  bool coasting = false;
  // Of the box's centre, pixels per second.
  cv::Point2f velocity;
  // Frames with a detection, and consecutive frames without one up to this
  // frame.
  int hits = 0;
  int misses = 0;
  // Since the track's first detection.
  absl::Duration age;
};

// The track the pilot follows: of the diver tracks, the one with the
// longest history (then more hits, then the lower id), so that a second
// diver or a brief occlusion does not switch it. Nothing when no diver is
// tracked.
std::optional<Track> PrimaryDiver(const std::vector<Track>& tracks);

class BoxTracker {
 public:
  // `params` must pass ValidateBoxTrackerParams.
  explicit BoxTracker(const BoxTrackerParams& params);

  // Feeds one frame's detections (any order; boxes in the image's pixels),
  // captured at `time`, of an image of size `image`. Returns the confirmed
  // tracks, most confident first (then by id), coasting ones included.
  // Time going backwards counts as no time passing. A change of image size
  // forgets every track first: pixel coordinates no longer compare.
  // Detections whose box is empty or whose box or confidence is not finite
  // are ignored.
  std::vector<Track> Update(const std::vector<Detection>& detections,
                            absl::Time time, cv::Size image);

  // Forgets every track and the latest frame time (a new stream, a long
  // gap); ids keep increasing.
  void Reset();

  const BoxTrackerParams& params() const { return params_; }

 private:
  using State = Eigen::Matrix<double, 8, 1>;
  using Covariance = Eigen::Matrix<double, 8, 8>;
  struct Filter {
    State x;  // x_min, y_min, x_max, y_max, then their velocities.
    Covariance p;
    uint32_t id;  // 0 until confirmed.
    ObjectClass object_class;
    float confidence;
    int hits;
    int misses;
    absl::Time first_seen;
    absl::Time last_hit;
    absl::Time time;       // Of the state.
    cv::Rect2f predicted;  // Clipped to the image, for the IoU gate.
    bool matched;          // A detection joined it this frame.
  };
  struct Candidate {
    float iou;
    int filter;
    int detection;
  };

  void Predict(Filter& f, absl::Time time) const;
  void Correct(Filter& f, const cv::Rect2f& box) const;
  void Start(const Detection& d, const cv::Rect2f& box, absl::Time time);

  BoxTrackerParams params_;
  cv::Size image_;
  absl::Time latest_ = absl::InfinitePast();  // The latest frame time seen.
  uint32_t next_id_ = 1;
  std::vector<Filter> filters_;
  // Scratch, kept so that a frame allocates nothing but its output.
  std::vector<cv::Rect2f> boxes_;  // Clipped detections (empty: ignored).
  std::vector<char> used_;         // Per detection: joined or started a track.
  std::vector<Candidate> candidates_;
  std::vector<int> order_;
};

}  // namespace diverlink::perception

#endif  // DIVERLINK_PERCEPTION_BOX_TRACKER_H_
