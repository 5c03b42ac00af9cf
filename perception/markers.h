// SPDX-License-Identifier: Apache-2.0
//
// Fiducial-marker cards as gestures (RoboChat-style; docs/markers.md): a
// deck (marker_deck.proto) says which ArUco or AprilTag marker stands for
// which gesture pair or one hand's gesture; MarkerGestureRecognizer finds
// the deck's markers in a frame (OpenCV's aruco module) and reports them as
// the diver's hands, so the decoder and its grammar take cards unchanged.
// PreferMarkers combines it with a hand-gesture recognizer: confident cards
// win a frame, else the hands are read.

#ifndef DIVERLINK_PERCEPTION_MARKERS_H_
#define DIVERLINK_PERCEPTION_MARKERS_H_

#include <array>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "opencv2/core.hpp"
#include "perception/gesture_recognizer.h"
#include "perception/marker_deck.pb.h"

namespace cv::aruco {
class Dictionary;
}

namespace diverlink::perception {

// A validated deck. Immutable; share it between sessions.
class MarkerCardDeck {
 public:
  // INVALID_ARGUMENT naming the problem: an unknown dictionary, an id
  // outside the dictionary or used twice, a card that shows nothing, a
  // negative size.
  static absl::StatusOr<std::shared_ptr<const MarkerCardDeck>> Create(
      const MarkerDeck& deck);
  // A deck file (protobuf text); errors carry path:line:column.
  static absl::StatusOr<std::shared_ptr<const MarkerCardDeck>> LoadFile(
      const std::string& path);
  // config/markers/default.textproto, compiled in.
  static absl::StatusOr<std::shared_ptr<const MarkerCardDeck>> Builtin();

  const MarkerDeck& proto() const { return deck_; }
  const cv::Ptr<cv::aruco::Dictionary>& dictionary() const {
    return dictionary_;
  }
  // The card of marker `id`, or null when the deck has none.
  const MarkerCard* Find(int id) const;
  // The first pair card showing `pair`, or null.
  const MarkerCard* FindPairCard(fsm::GesturePair pair) const;
  // The first one-hand card showing `gesture`, or null.
  const MarkerCard* FindHandCard(fsm::Gesture gesture) const;

 private:
  MarkerCardDeck() = default;
  MarkerDeck deck_;
  cv::Ptr<cv::aruco::Dictionary> dictionary_;
  std::map<int, int> index_;  // Marker id -> card index.
};

// Pinhole intrinsics in pixels (no distortion).
struct CameraIntrinsics {
  float fx = 0, fy = 0, cx = 0, cy = 0;
};

struct DetectedMarker {
  int id = 0;
  std::array<cv::Point2f, 4> corners;  // Clockwise from top-left, pixels.
  float side_px = 0;                   // Mean side length in the image.
  // With intrinsics: the marker's position in the camera frame, metres.
  std::optional<cv::Vec3d> position_m;
  std::optional<cv::Vec3d> rotation;  // Rodrigues vector.
};

// The deck's markers in a BGR8 (or gray) frame; markers of the dictionary
// that the deck has no card for are left out.
std::vector<DetectedMarker> DetectMarkers(
    const cv::Mat& image, const MarkerCardDeck& deck,
    const std::optional<CameraIntrinsics>& intrinsics = std::nullopt);

class MarkerGestureRecognizer : public GestureRecognizer {
 public:
  MarkerGestureRecognizer(std::shared_ptr<const MarkerCardDeck> deck,
                          std::optional<CameraIntrinsics> intrinsics);

  // A pair card gives both hands (the card's box for each); otherwise the
  // two largest one-hand cards are the hands, the one on the image's right
  // the diver's left (a lone one takes the side of its image half). A pair
  // card, when seen, wins over one-hand cards. Confidence: side /
  // confident_side_px, at most 1.
  absl::StatusOr<std::vector<HandDetection>> Recognize(
      const cv::Mat& bgr, absl::Time time) override;
  void Reset() override {}

  // The markers of the last Recognize (for pose reporting).
  const std::vector<DetectedMarker>& last_markers() const { return last_; }
  const MarkerCardDeck& deck() const { return *deck_; }

 private:
  std::shared_ptr<const MarkerCardDeck> deck_;
  std::optional<CameraIntrinsics> intrinsics_;
  std::vector<DetectedMarker> last_;
};

// MARKER_MODE_BOTH: cards first; when they give both hands, each read with
// full confidence (side >= confident_side_px), they are the frame's hands
// and the hand recognizer does not run (it would only cost time); else the
// hand recognizer's hands, or, when it finds none, whatever cards were
// seen.
class PreferMarkers : public GestureRecognizer {
 public:
  PreferMarkers(std::unique_ptr<MarkerGestureRecognizer> markers,
                std::unique_ptr<GestureRecognizer> hands);
  absl::StatusOr<std::vector<HandDetection>> Recognize(
      const cv::Mat& bgr, absl::Time time) override;
  void Reset() override;

 private:
  std::unique_ptr<MarkerGestureRecognizer> markers_;
  std::unique_ptr<GestureRecognizer> hands_;
};

// Card `id` of `deck` as printed: its marker `marker_px` wide, centred on
// a white card with a quiet zone of a quarter marker on each side. BGR8.
cv::Mat CardImage(const MarkerCardDeck& deck, int id, int marker_px);

// A printable sheet of every card of `deck`: each marker `marker_px` wide
// with a white margin and its label and id below, in rows. White
// background, BGR8.
cv::Mat RenderDeckSheet(const MarkerCardDeck& deck, int marker_px = 200,
                        int columns = 6);

}  // namespace diverlink::perception

#endif  // DIVERLINK_PERCEPTION_MARKERS_H_
