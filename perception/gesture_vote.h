// SPDX-License-Identifier: Apache-2.0
//
// Steadies any gesture recognizer over time. Each hand it reports is named
// by a vote over the last frames of its side, so that one frame misread
// inside a gesture's hold (a finger lost to blur or backscatter) no longer
// breaks the decoder's N consecutive frames (shared/spec/gestures.md).
//
// The vote renames hands, it never invents them: a hand is reported only in
// a frame where the wrapped recognizer found it, with that frame's box, so
// a frame with no hands still releases a token. The winner is the gesture
// with the highest sum of confidences over the side's last `window_frames`
// frames (a frame without a hand on that side adds nothing); a tie goes to
// the newest frame's gesture. A new gesture therefore takes over once it
// out-scores the old one inside the window: after about half the window.
// Frames more than kMaxGap apart (a dropped link the client resumed after,
// a paused camera) do not vote together: the vote starts over.

#ifndef DIVERLINK_PERCEPTION_GESTURE_VOTE_H_
#define DIVERLINK_PERCEPTION_GESTURE_VOTE_H_

#include <array>
#include <memory>
#include <optional>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "perception/gesture_recognizer.h"

namespace diverlink::perception {

// The windows the server and the evaluation use unless told, chosen on the
// sim's val split (docs/gestures.md): the detector's and the region
// pipeline's own readings gain from a vote over 5 frames; the gesture CNN's
// readings of the detector's hands, misread more rarely, from one over 3
// (longer windows lag each new gesture by more than they fix).
inline constexpr int kDefaultVoteFrames = 5;
inline constexpr int kDefaultVoteFramesDetectorCnn = 3;
// The one of the two for a recognizer, by whether the CNN reads the
// detector's hands.
constexpr int DefaultVoteFrames(bool cnn_reads_detected_hands) {
  return cnn_reads_detected_hands ? kDefaultVoteFramesDetectorCnn
                                  : kDefaultVoteFrames;
}

class GestureVote : public GestureRecognizer {
 public:
  // The largest window accepted (seconds of video at any frame rate the
  // decoder's hold makes sense for).
  static constexpr int kMaxWindowFrames = 30;
  // A longer pause between two frames' times starts the vote over: the
  // diver may have changed gestures unseen. Far above a frame interval at
  // any camera rate the decoder's hold makes sense for.
  static constexpr absl::Duration kMaxGap = absl::Seconds(1);

  // INVALID_ARGUMENT unless 1 <= window_frames <= kMaxWindowFrames; 1 passes
  // the hands through as they are.
  static absl::StatusOr<std::unique_ptr<GestureVote>> Create(
      int window_frames, std::unique_ptr<GestureRecognizer> hands);

  // The wrapped recognizer's hands, each renamed by its side's vote; its
  // confidence becomes the winner's mean confidence over the window. An
  // error of the wrapped recognizer is returned and changes no vote.
  absl::StatusOr<std::vector<HandDetection>> Recognize(
      const cv::Mat& bgr, absl::Time time) override;
  void Reset() override;

 private:
  struct Seen {
    std::optional<fsm::Gesture> gesture;  // None: no hand on the side.
    float confidence = 0;
  };
  // The last window_frames_ frames of one side, oldest overwritten first.
  struct SideHistory {
    std::vector<Seen> frames;
    size_t next = 0;
  };

  GestureVote(int window_frames, std::unique_ptr<GestureRecognizer> hands);
  void ForgetVotes();
  void Record(HandSide side, const HandDetection* hand);
  void Rename(HandDetection& hand) const;

  int window_frames_;
  std::unique_ptr<GestureRecognizer> hands_;
  std::array<SideHistory, 2> sides_;     // Indexed by HandSide.
  std::optional<absl::Time> last_time_;  // Of the last frame recorded.
};

}  // namespace diverlink::perception

#endif  // DIVERLINK_PERCEPTION_GESTURE_VOTE_H_
