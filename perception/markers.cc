// SPDX-License-Identifier: Apache-2.0

#include "perception/markers.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include "absl/strings/str_cat.h"
#include "common/textproto.h"
#include "opencv2/aruco.hpp"
#include "opencv2/imgproc.hpp"

namespace diverlink::perception {
namespace {

struct NamedDictionary {
  const char* name;
  cv::aruco::PREDEFINED_DICTIONARY_NAME id;
};

constexpr NamedDictionary kDictionaries[] = {
    {"apriltag_36h11", cv::aruco::DICT_APRILTAG_36h11},
    {"apriltag_25h9", cv::aruco::DICT_APRILTAG_25h9},
    {"apriltag_16h5", cv::aruco::DICT_APRILTAG_16h5},
    {"aruco_4x4_50", cv::aruco::DICT_4X4_50},
    {"aruco_5x5_100", cv::aruco::DICT_5X5_100},
    {"aruco_6x6_250", cv::aruco::DICT_6X6_250},
    {"aruco_original", cv::aruco::DICT_ARUCO_ORIGINAL},
};

constexpr char kDefaultDictionary[] = "apriltag_36h11";
constexpr float kDefaultMarkerSizeM = 0.1f;
constexpr float kDefaultConfidentSidePx = 24;

float SideLength(const std::array<cv::Point2f, 4>& c) {
  float total = 0;
  for (int i = 0; i < 4; ++i) {
    const cv::Point2f d =
        c[static_cast<size_t>(i)] - c[static_cast<size_t>((i + 1) % 4)];
    total += std::sqrt(d.dot(d));
  }
  return total / 4;
}

cv::Rect2f BoxOf(const DetectedMarker& m, const cv::Size& image) {
  float x0 = m.corners[0].x, x1 = x0, y0 = m.corners[0].y, y1 = y0;
  for (const cv::Point2f& p : m.corners) {
    x0 = std::min(x0, p.x);
    x1 = std::max(x1, p.x);
    y0 = std::min(y0, p.y);
    y1 = std::max(y1, p.y);
  }
  const cv::Rect2f box(x0, y0, x1 - x0, y1 - y0);
  return box & cv::Rect2f(0, 0, static_cast<float>(image.width),
                          static_cast<float>(image.height));
}

fsm::Gesture ToGesture(grammar::HandGesture g) {
  return static_cast<fsm::Gesture>(static_cast<int>(g));
}

}  // namespace

absl::StatusOr<std::shared_ptr<const MarkerCardDeck>> MarkerCardDeck::Create(
    const MarkerDeck& deck) {
  std::shared_ptr<MarkerCardDeck> out(new MarkerCardDeck());
  out->deck_ = deck;
  MarkerDeck& d = out->deck_;
  if (d.dictionary().empty()) d.set_dictionary(kDefaultDictionary);
  if (d.marker_size_m() == 0) d.set_marker_size_m(kDefaultMarkerSizeM);
  if (d.confident_side_px() == 0)
    d.set_confident_side_px(kDefaultConfidentSidePx);
  const auto named = std::find_if(
      std::begin(kDictionaries), std::end(kDictionaries),
      [&](const NamedDictionary& n) { return d.dictionary() == n.name; });
  if (named == std::end(kDictionaries)) {
    return absl::InvalidArgumentError(
        absl::StrCat("dictionary: unknown \"", d.dictionary(),
                     "\" (apriltag_36h11, apriltag_25h9, apriltag_16h5, "
                     "aruco_4x4_50, aruco_5x5_100, aruco_6x6_250, "
                     "aruco_original)"));
  }
  if (!(d.marker_size_m() > 0) || !(d.confident_side_px() > 0)) {
    return absl::InvalidArgumentError(
        "marker_size_m and confident_side_px: must be positive");
  }
  out->dictionary_ = cv::aruco::getPredefinedDictionary(named->id);
  const int size = out->dictionary_->bytesList.rows;
  for (int i = 0; i < d.card_size(); ++i) {
    const MarkerCard& card = d.card(i);
    if (card.id() < 0 || card.id() >= size) {
      return absl::InvalidArgumentError(
          absl::StrCat("card ", i, ": id ", card.id(), " is not in ",
                       d.dictionary(), " (0-", size - 1, ")"));
    }
    if (card.shows_case() == MarkerCard::SHOWS_NOT_SET) {
      return absl::InvalidArgumentError(absl::StrCat(
          "card ", i, " (id ", card.id(), "): shows neither pair nor gesture"));
    }
    // Text format takes a number for an enum, and proto3 keeps numbers it
    // has no name for: one would index past the grammar's pair table.
    for (const auto& [field, gesture] :
         {std::pair{"gesture", card.gesture()},
          std::pair{"pair.left", card.pair().left()},
          std::pair{"pair.right", card.pair().right()}}) {
      if (!grammar::HandGesture_IsValid(gesture)) {
        return absl::InvalidArgumentError(absl::StrCat(
            "card ", i, " (id ", card.id(), "): ", field, " ", gesture,
            " is not one of ZERO-FIVE, LEFT, RIGHT, PIC, OK"));
      }
    }
    if (!out->index_.emplace(card.id(), i).second) {
      return absl::InvalidArgumentError(
          absl::StrCat("card ", i, ": id ", card.id(), " is used twice"));
    }
  }
  return std::shared_ptr<const MarkerCardDeck>(std::move(out));
}

absl::StatusOr<std::shared_ptr<const MarkerCardDeck>> MarkerCardDeck::LoadFile(
    const std::string& path) {
  MarkerDeck deck;
  if (absl::Status s = ReadTextProtoFile(path, deck); !s.ok()) return s;
  auto created = Create(deck);
  if (!created.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": ", created.status().message()));
  }
  return created;
}

const MarkerCard* MarkerCardDeck::Find(int id) const {
  const auto it = index_.find(id);
  return it == index_.end() ? nullptr : &deck_.card(it->second);
}

const MarkerCard* MarkerCardDeck::FindPairCard(fsm::GesturePair pair) const {
  for (const MarkerCard& card : deck_.card()) {
    if (card.has_pair() && ToGesture(card.pair().left()) == pair.left &&
        ToGesture(card.pair().right()) == pair.right) {
      return &card;
    }
  }
  return nullptr;
}

const MarkerCard* MarkerCardDeck::FindHandCard(fsm::Gesture gesture) const {
  for (const MarkerCard& card : deck_.card()) {
    if (card.shows_case() == MarkerCard::kGesture &&
        ToGesture(card.gesture()) == gesture) {
      return &card;
    }
  }
  return nullptr;
}

std::vector<DetectedMarker> DetectMarkers(
    const cv::Mat& image, const MarkerCardDeck& deck,
    const std::optional<CameraIntrinsics>& intrinsics) {
  std::vector<std::vector<cv::Point2f>> corners;
  std::vector<int> ids;
  cv::aruco::detectMarkers(image, deck.dictionary(), corners, ids,
                           cv::aruco::DetectorParameters::create());
  std::vector<DetectedMarker> out;
  std::vector<std::vector<cv::Point2f>> kept;
  for (size_t i = 0; i < ids.size(); ++i) {
    if (deck.Find(ids[i]) == nullptr) continue;
    DetectedMarker m;
    m.id = ids[i];
    std::copy(corners[i].begin(), corners[i].end(), m.corners.begin());
    m.side_px = SideLength(m.corners);
    out.push_back(m);
    kept.push_back(corners[i]);
  }
  if (intrinsics && !kept.empty()) {
    const cv::Matx33d camera(intrinsics->fx, 0, intrinsics->cx, 0,
                             intrinsics->fy, intrinsics->cy, 0, 0, 1);
    std::vector<cv::Vec3d> rotations, translations;
    cv::aruco::estimatePoseSingleMarkers(kept, deck.proto().marker_size_m(),
                                         camera, cv::noArray(), rotations,
                                         translations);
    for (size_t i = 0; i < out.size(); ++i) {
      out[i].rotation = rotations[i];
      out[i].position_m = translations[i];
    }
  }
  return out;
}

MarkerGestureRecognizer::MarkerGestureRecognizer(
    std::shared_ptr<const MarkerCardDeck> deck,
    std::optional<CameraIntrinsics> intrinsics)
    : deck_(std::move(deck)), intrinsics_(intrinsics) {}

absl::StatusOr<std::vector<HandDetection>> MarkerGestureRecognizer::Recognize(
    const cv::Mat& bgr, absl::Time) {
  last_ = DetectMarkers(bgr, *deck_, intrinsics_);
  const float confident = deck_->proto().confident_side_px();
  auto hand = [&](const DetectedMarker& m, fsm::Gesture g, HandSide side) {
    HandDetection h;
    h.box = BoxOf(m, bgr.size());
    h.gesture = g;
    h.side = side;
    h.confidence = std::min(1.0f, m.side_px / confident);
    h.marker_id = m.id;
    return h;
  };
  // The largest pair card, else the two largest one-hand cards.
  const DetectedMarker* pair = nullptr;
  std::vector<const DetectedMarker*> singles;
  for (const DetectedMarker& m : last_) {
    const MarkerCard& card = *deck_->Find(m.id);
    if (card.has_pair()) {
      if (pair == nullptr || m.side_px > pair->side_px) pair = &m;
    } else {
      singles.push_back(&m);
    }
  }
  std::vector<HandDetection> hands;
  if (pair != nullptr) {
    const GesturePairCard& p = deck_->Find(pair->id)->pair();
    hands.push_back(hand(*pair, ToGesture(p.left()), HandSide::kLeft));
    hands.push_back(hand(*pair, ToGesture(p.right()), HandSide::kRight));
    return hands;
  }
  std::sort(singles.begin(), singles.end(),
            [](const DetectedMarker* a, const DetectedMarker* b) {
              return a->side_px > b->side_px;
            });
  if (singles.size() > 2) singles.resize(2);
  auto centre_x = [](const DetectedMarker* m) {
    return (m->corners[0].x + m->corners[1].x + m->corners[2].x +
            m->corners[3].x) /
           4;
  };
  for (const DetectedMarker* m : singles) {
    // The camera faces the diver: the card on the image's right is in the
    // diver's left hand.
    const bool on_right =
        singles.size() == 2
            ? centre_x(m) > centre_x(singles[0] == m ? singles[1] : singles[0])
            : centre_x(m) > static_cast<float>(bgr.cols) / 2;
    hands.push_back(hand(*m, ToGesture(deck_->Find(m->id)->gesture()),
                         on_right ? HandSide::kLeft : HandSide::kRight));
  }
  return hands;
}

PreferMarkers::PreferMarkers(std::unique_ptr<MarkerGestureRecognizer> markers,
                             std::unique_ptr<GestureRecognizer> hands)
    : markers_(std::move(markers)), hands_(std::move(hands)) {}

absl::StatusOr<std::vector<HandDetection>> PreferMarkers::Recognize(
    const cv::Mat& bgr, absl::Time time) {
  auto cards = markers_->Recognize(bgr, time);
  if (!cards.ok()) return cards.status();
  const bool confident =
      TokenOf(*cards).has_value() &&
      std::all_of(cards->begin(), cards->end(),
                  [](const HandDetection& h) { return h.confidence >= 1.0f; });
  if (confident) return cards;
  auto hands = hands_->Recognize(bgr, time);
  if (!hands.ok() || !hands->empty()) return hands;
  return cards;
}

void PreferMarkers::Reset() {
  markers_->Reset();
  hands_->Reset();
}

cv::Mat CardImage(const MarkerCardDeck& deck, int id, int marker_px) {
  const int margin = marker_px / 4;
  cv::Mat card(marker_px + 2 * margin, marker_px + 2 * margin, CV_8UC3,
               cv::Scalar(255, 255, 255));
  cv::Mat marker;
  cv::aruco::drawMarker(deck.dictionary(), id, marker_px, marker, 1);
  cv::cvtColor(marker, card(cv::Rect(margin, margin, marker_px, marker_px)),
               cv::COLOR_GRAY2BGR);
  return card;
}

cv::Mat RenderDeckSheet(const MarkerCardDeck& deck, int marker_px,
                        int columns) {
  const int cards = deck.proto().card_size();
  const int rows = (cards + columns - 1) / columns;
  // A quiet zone of half a marker around each one keeps the detector from
  // merging neighbours; the label goes in the bottom margin.
  const int cell_w = marker_px * 3 / 2;
  const int cell_h = marker_px * 3 / 2 + marker_px / 4;
  cv::Mat sheet(std::max(rows, 1) * cell_h, columns * cell_w, CV_8UC3,
                cv::Scalar(255, 255, 255));
  for (int i = 0; i < cards; ++i) {
    const MarkerCard& card = deck.proto().card(i);
    const int x = (i % columns) * cell_w + marker_px / 4;
    const int y = (i / columns) * cell_h + marker_px / 4;
    const cv::Mat image = CardImage(deck, card.id(), marker_px);
    image.copyTo(sheet(cv::Rect(x - marker_px / 4, y - marker_px / 4,
                                image.cols, image.rows)));
    const double scale = marker_px / 220.0;
    cv::putText(sheet, absl::StrCat(card.label(), "  #", card.id()),
                cv::Point(x, y + marker_px + marker_px / 5),
                cv::FONT_HERSHEY_SIMPLEX, scale, cv::Scalar(0, 0, 0),
                std::max(1, marker_px / 100), cv::LINE_AA);
  }
  return sheet;
}

}  // namespace diverlink::perception
