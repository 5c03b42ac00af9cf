// SPDX-License-Identifier: Apache-2.0
//
// Marker cards as gestures (perception/markers.h): the built-in deck covers
// the default grammar, bad decks are refused by name, the printable sheet
// reads back, cards become the diver's hands with the side rule, pose from
// intrinsics, and the rule that decides between cards and hands.

#include "perception/markers.h"

#include <fstream>
#include <set>
#include <string>
#include <vector>

#include "fsm/builtin_grammars.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "opencv2/imgcodecs.hpp"
#include "tests/server_process.h"

namespace diverlink::perception {
namespace {

using ::testing::HasSubstr;

std::shared_ptr<const MarkerCardDeck> Deck() {
  auto deck = MarkerCardDeck::Builtin();
  EXPECT_TRUE(deck.ok()) << deck.status();
  return *deck;
}

// Card `id` pasted into `frame` with its marker `side` pixels wide at
// `top_left`.
void DrawCard(const MarkerCardDeck& deck, int id, int side, cv::Point top_left,
              cv::Mat& frame) {
  const cv::Mat card = CardImage(deck, id, side);
  card.copyTo(frame(cv::Rect(top_left.x - side / 4, top_left.y - side / 4,
                             card.cols, card.rows)));
}

cv::Mat Frame() { return cv::Mat(480, 640, CV_8UC3, cv::Scalar(90, 110, 60)); }

TEST(MarkerDeckTest, TheBuiltInDeckHasAPairCardForEveryDefaultToken) {
  const auto deck = Deck();
  auto grammar = fsm::LoadBuiltinGrammar("default");
  ASSERT_TRUE(grammar.ok()) << grammar.status();
  EXPECT_EQ(deck->proto().dictionary(), "apriltag_36h11");
  std::set<std::pair<int, int>> pairs;
  std::set<int> gestures;
  for (const MarkerCard& card : deck->proto().card()) {
    ASSERT_FALSE(card.label().empty()) << card.id();
    if (card.has_pair()) {
      pairs.insert({card.pair().left(), card.pair().right()});
    } else {
      gestures.insert(card.gesture());
    }
  }
  for (int t = 0; t < (*grammar)->token_count(); ++t) {
    const fsm::Grammar::Token& token = (*grammar)->token(t);
    EXPECT_TRUE(pairs.contains({static_cast<int>(token.pair.left),
                                static_cast<int>(token.pair.right)}))
        << token.name;
  }
  EXPECT_EQ(gestures.size(), static_cast<size_t>(fsm::kGestureCount));
}

TEST(MarkerDeckTest, BadDecksAreRefusedByName) {
  struct Case {
    std::string text;
    const char* error;
  };
  const std::vector<Case> cases = {
      {"dictionary: \"qr\"", "dictionary: unknown \"qr\""},
      {"card { id: 600 gesture: OK }", "id 600 is not in apriltag_36h11"},
      {"card { id: -1 gesture: OK }", "id -1 is not in"},
      {"card { id: 3 gesture: OK } card { id: 3 gesture: ONE }",
       "id 3 is used twice"},
      {"card { id: 4 label: \"x\" }", "shows neither pair nor gesture"},
      {"marker_size_m: -0.1", "must be positive"},
      {"card { id: 1 gesture: 42 }", "card 0 (id 1): gesture 42 is not one of"},
      {"card { id: 2 pair { left: OK right: 77 } }",
       "card 0 (id 2): pair.right 77 is not one of"},
  };
  for (const Case& c : cases) {
    const std::string path = testing::MakeTempDir() + "/deck.textproto";
    std::ofstream(path) << c.text;
    auto deck = MarkerCardDeck::LoadFile(path);
    ASSERT_FALSE(deck.ok()) << c.text;
    EXPECT_EQ(deck.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(deck.status().message(), HasSubstr(c.error)) << c.text;
    EXPECT_THAT(deck.status().message(), HasSubstr(path)) << c.text;
  }
  const std::string path = testing::MakeTempDir() + "/deck.textproto";
  std::ofstream(path) << "card { id: 1\n gesture: WAVE }";
  auto syntax = MarkerCardDeck::LoadFile(path);
  ASSERT_FALSE(syntax.ok());
  EXPECT_THAT(syntax.status().message(), HasSubstr(path + ":2:"));
  EXPECT_EQ(MarkerCardDeck::LoadFile("/nonexistent/deck").status().code(),
            absl::StatusCode::kNotFound);
}

TEST(MarkerDeckTest, ThePrintedSheetReadsBackCardForCard) {
  const auto deck = Deck();
  const cv::Mat sheet = RenderDeckSheet(*deck, 120);
  // Through a PNG file, as it would be printed.
  const std::string path = testing::MakeTempDir() + "/deck.png";
  ASSERT_TRUE(cv::imwrite(path, sheet));
  const cv::Mat read = cv::imread(path);
  ASSERT_FALSE(read.empty());
  std::multiset<int> seen;
  for (const DetectedMarker& m : DetectMarkers(read, *deck)) seen.insert(m.id);
  std::multiset<int> expected;
  for (const MarkerCard& card : deck->proto().card())
    expected.insert(card.id());
  EXPECT_EQ(seen, expected);
}

TEST(MarkerDeckTest, TheDeckCommandWritesASheetThatReadsBack) {
  const std::string dir = testing::MakeTempDir();
  const testing::ExitResult made = testing::RunToExit(
      DIVERLINK_BINARY_DIR "/sim/diverlink-synth",
      {"marker-deck", "--out=" + dir + "/deck.png", "--marker_px=100"},
      absl::Seconds(60));
  ASSERT_EQ(made.exit_code, 0) << made.log;
  EXPECT_THAT(made.log, HasSubstr("37 cards (apriltag_36h11)"));
  const cv::Mat sheet = cv::imread(dir + "/deck.png");
  ASSERT_FALSE(sheet.empty());
  EXPECT_EQ(DetectMarkers(sheet, *Deck()).size(), 37u);

  const testing::ExitResult bad = testing::RunToExit(
      DIVERLINK_BINARY_DIR "/sim/diverlink-synth",
      {"marker-deck", "--out=" + dir + "/x.png", "--deck=/nonexistent"},
      absl::Seconds(60));
  EXPECT_NE(bad.exit_code, 0);
  EXPECT_THAT(bad.log, HasSubstr("/nonexistent"));
}

TEST(MarkerRecognizerTest, APairCardIsBothHands) {
  const auto deck = Deck();
  cv::Mat frame = Frame();
  DrawCard(*deck, 2, 80, {300, 200}, frame);  // HOVER: five, five.
  MarkerGestureRecognizer cards(deck, std::nullopt);
  auto hands = cards.Recognize(frame, absl::UnixEpoch());
  ASSERT_TRUE(hands.ok());
  ASSERT_EQ(hands->size(), 2u);
  const auto token = TokenOf(*hands);
  ASSERT_TRUE(token.has_value());
  EXPECT_EQ(token->left, fsm::Gesture::kFive);
  EXPECT_EQ(token->right, fsm::Gesture::kFive);
  for (const HandDetection& h : *hands) {
    EXPECT_EQ(h.marker_id, 2);
    EXPECT_FLOAT_EQ(h.confidence, 1.0f);
    EXPECT_NEAR(h.box.x, 300, 2);
    EXPECT_NEAR(h.box.width, 80, 3);
  }
}

TEST(MarkerRecognizerTest, TwoHandCardsTakeTheirSidesFromThePicture) {
  const auto deck = Deck();
  cv::Mat frame = Frame();
  // Facing the camera, the diver's left hand is on the image's right.
  DrawCard(*deck, 109, 70, {450, 200}, frame);  // ok
  DrawCard(*deck, 105, 70, {120, 210}, frame);  // five
  MarkerGestureRecognizer cards(deck, std::nullopt);
  auto hands = cards.Recognize(frame, absl::UnixEpoch());
  ASSERT_TRUE(hands.ok());
  const auto token = TokenOf(*hands);
  ASSERT_TRUE(token.has_value());
  EXPECT_EQ(token->left, fsm::Gesture::kOk);  // NUM 5.
  EXPECT_EQ(token->right, fsm::Gesture::kFive);
  // A lone card: the side of its image half, and no token.
  cv::Mat lone = Frame();
  DrawCard(*deck, 101, 16, {500, 100}, lone);
  hands = cards.Recognize(lone, absl::UnixEpoch());
  ASSERT_TRUE(hands.ok());
  ASSERT_EQ(hands->size(), 1u);
  EXPECT_EQ((*hands)[0].side, HandSide::kLeft);
  EXPECT_EQ((*hands)[0].gesture, fsm::Gesture::kOne);
  EXPECT_NEAR((*hands)[0].confidence, 16.0f / 24.0f, 0.05f);
  EXPECT_FALSE(TokenOf(*hands).has_value());
}

TEST(MarkerRecognizerTest, MarkersTheDeckLacksAreIgnored) {
  const auto deck = Deck();
  cv::Mat frame = Frame();
  DrawCard(*deck, 300, 80, {300, 200}, frame);  // In 36h11, not in the deck.
  DrawCard(*deck, 3, 80, {60, 200}, frame);
  const auto markers = DetectMarkers(frame, *deck);
  ASSERT_EQ(markers.size(), 1u);
  EXPECT_EQ(markers[0].id, 3);
}

TEST(MarkerRecognizerTest, PoseFromIntrinsics) {
  const auto deck = Deck();
  cv::Mat frame = Frame();
  // A 0.1 m marker 100 px wide at f = 500 px is 0.5 m away, centred at
  // (370, 250), 50 px right of and 10 px below the principal point.
  DrawCard(*deck, 0, 100, {320, 200}, frame);
  const auto markers =
      DetectMarkers(frame, *deck, CameraIntrinsics{500, 500, 320, 240});
  ASSERT_EQ(markers.size(), 1u);
  ASSERT_TRUE(markers[0].position_m.has_value());
  const cv::Vec3d p = *markers[0].position_m;
  EXPECT_NEAR(p[2], 0.5, 0.02);
  EXPECT_NEAR(p[0], 0.05, 0.005);
  EXPECT_NEAR(p[1], 0.01, 0.005);
  EXPECT_FALSE(DetectMarkers(frame, *deck)[0].position_m.has_value());
}

// A hand recognizer standing in for the CNN pipelines: it reports one
// fixed token and counts its calls.
class FixedHands : public GestureRecognizer {
 public:
  explicit FixedHands(int& calls) : calls_(calls) {}
  absl::StatusOr<std::vector<HandDetection>> Recognize(const cv::Mat&,
                                                       absl::Time) override {
    ++calls_;
    return std::vector<HandDetection>{
        {cv::Rect2f(0, 0, 10, 10), fsm::Gesture::kOk, HandSide::kLeft, 0.9f,
         std::nullopt},
        {cv::Rect2f(20, 0, 10, 10), fsm::Gesture::kOk, HandSide::kRight, 0.9f,
         std::nullopt}};
  }
  void Reset() override {}

 private:
  int& calls_;
};

TEST(PreferMarkersTest, ConfidentCardsWinElseTheHandsAreRead) {
  const auto deck = Deck();
  int calls = 0;
  PreferMarkers both(
      std::make_unique<MarkerGestureRecognizer>(deck, std::nullopt),
      std::make_unique<FixedHands>(calls));
  cv::Mat card = Frame();
  DrawCard(*deck, 0, 80, {300, 200}, card);  // STOP
  auto hands = both.Recognize(card, absl::UnixEpoch());
  ASSERT_TRUE(hands.ok());
  EXPECT_EQ(TokenOf(*hands)->left, fsm::Gesture::kZero);
  EXPECT_EQ((*hands)[0].marker_id, 0);
  EXPECT_EQ(calls, 0);  // The hand pipeline did not run.

  // A card too small to be sure of: the hands decide.
  cv::Mat small = Frame();
  DrawCard(*deck, 0, 16, {300, 200}, small);
  hands = both.Recognize(small, absl::UnixEpoch());
  ASSERT_TRUE(hands.ok());
  EXPECT_EQ(calls, 1);
  EXPECT_EQ(TokenOf(*hands)->left, fsm::Gesture::kOk);
  EXPECT_FALSE((*hands)[0].marker_id.has_value());

  // No card: the hands.
  hands = both.Recognize(Frame(), absl::UnixEpoch());
  ASSERT_TRUE(hands.ok());
  EXPECT_EQ(calls, 2);
  EXPECT_EQ(TokenOf(*hands)->right, fsm::Gesture::kOk);
}

}  // namespace
}  // namespace diverlink::perception
