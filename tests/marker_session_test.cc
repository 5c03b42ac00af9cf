// SPDX-License-Identifier: Apache-2.0
//
// The six test instructions of gestures.md shown as marker cards, through a
// real diverlinkd: a session that reads cards (MARKERS_ONLY, and BOTH with
// the hand pipeline running) decodes them with the default grammar
// unchanged, reporting the cards as hands from markers, with their pose
// when the camera's intrinsics are known; and the same six held up as cards
// by a diver the sim renders in the pool, water effects and all.

#include <string>
#include <vector>

#include "client/scripted_session.h"
#include "client/session_stream.h"
#include "gmock/gmock.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "opencv2/imgcodecs.hpp"
#include "perception/markers.h"
#include "sim/renderer.h"
#include "sim/simulation.h"
#include "tests/server_process.h"

namespace diverlink {
namespace {

using ::testing::ElementsAre;

// The deck's card for a gesture pair: the pair card when there is one,
// else the two one-hand cards (the diver's left hand on the image's right).
std::vector<int> CardsFor(const perception::MarkerCardDeck& deck,
                          const v1::GestureToken& token) {
  // The API's gestures are the grammar's, shifted by UNSPECIFIED.
  const auto gesture = [](v1::Gesture g) {
    return static_cast<fsm::Gesture>(static_cast<int>(g) - 1);
  };
  const fsm::GesturePair pair{gesture(token.left()), gesture(token.right())};
  if (const perception::MarkerCard* card = deck.FindPairCard(pair)) {
    return {card->id()};
  }
  return {deck.FindHandCard(pair.left)->id(),
          deck.FindHandCard(pair.right)->id()};
}

// A 640x480 frame showing the cards for `token` (none: an empty scene).
std::string CardFrame(const perception::MarkerCardDeck& deck,
                      const v1::GestureToken* token) {
  cv::Mat frame(480, 640, CV_8UC3, cv::Scalar(120, 100, 40));
  if (token != nullptr) {
    const std::vector<int> cards = CardsFor(deck, *token);
    const std::vector<cv::Point> at =
        cards.size() == 1 ? std::vector<cv::Point>{{270, 170}}
                          : std::vector<cv::Point>{{420, 180}, {120, 180}};
    for (size_t i = 0; i < cards.size(); ++i) {
      const cv::Mat card = perception::CardImage(deck, cards[i], 80);
      card.copyTo(frame(cv::Rect(at[i], card.size())));
    }
  }
  std::vector<uchar> jpeg;
  cv::imencode(".jpg", frame, jpeg, {cv::IMWRITE_JPEG_QUALITY, 85});
  return std::string(jpeg.begin(), jpeg.end());
}

class MarkerSessionTest : public ::testing::TestWithParam<v1::MarkerMode> {
 protected:
  void SetUp() override {
    auto server = testing::ServerProcess::Start({});
    ASSERT_TRUE(server.ok()) << server.status();
    server_ = *std::move(server);
    stub_ = v1::DiverLink::NewStub(grpc::CreateChannel(
        server_->address(), grpc::InsecureChannelCredentials()));
    auto deck = perception::MarkerCardDeck::Builtin();
    ASSERT_TRUE(deck.ok());
    deck_ = *deck;
  }

  std::unique_ptr<testing::ServerProcess> server_;
  std::unique_ptr<v1::DiverLink::Stub> stub_;
  std::shared_ptr<const perception::MarkerCardDeck> deck_;
};

TEST_P(MarkerSessionTest, TheSixInstructionsDecodeFromCards) {
  v1::OpenSession open;
  open.set_session_id("cards");
  open.mutable_pipelines()->set_diver_detector(v1::DIVER_DETECTOR_NONE);
  open.mutable_pipelines()->set_marker_mode(GetParam());
  v1::CameraInfo& camera = *open.mutable_robot()->mutable_camera();
  camera.set_fx(500);
  camera.set_fy(500);
  camera.set_cx(320);
  camera.set_cy(240);
  auto stream = client::SessionStream::Open(*stub_, open);
  ASSERT_TRUE(stream.ok()) << stream.status();
  const v1::PipelineConfig& pipelines =
      (*stream)->opened().session().pipelines();
  EXPECT_EQ(pipelines.marker_mode(), GetParam());
  // Cards only: no hand pipeline runs, and the session says so.
  EXPECT_EQ(pipelines.gesture_recognizer(),
            GetParam() == v1::MARKER_MODE_MARKERS_ONLY
                ? v1::GESTURE_RECOGNIZER_NONE
                : v1::GESTURE_RECOGNIZER_DETECTOR_CNN);

  // The scripted diver's tokens (wrong gestures in transitions included),
  // shown as cards instead of sent as client tokens.
  const std::vector<v1::Frame> script = client::ScriptFrames(
      client::SixTestInstructions(), client::ScriptOptions());
  std::vector<std::string> texts;
  int pose_reported = 0;
  for (v1::Frame frame : script) {
    const bool shown = frame.has_client_token();
    const v1::GestureToken token = frame.client_token();
    frame.clear_client_token();
    frame.mutable_image()->set_encoding(v1::Image::JPEG);
    frame.mutable_image()->set_data(
        CardFrame(*deck_, shown ? &token : nullptr));
    auto result = (*stream)->Send(frame);
    ASSERT_TRUE(result.ok()) << result.status();
    ASSERT_EQ(result->status().code(), 0) << result->status().message();
    if (result->has_instruction())
      texts.push_back(result->instruction().text());
    if (!shown) {
      EXPECT_EQ(result->markers_size(), 0) << frame.sequence();
      continue;
    }
    ASSERT_EQ(result->hands_size(), 2) << frame.sequence();
    for (const v1::HandDetection& hand : result->hands()) {
      EXPECT_EQ(hand.source(), v1::DETECTION_SOURCE_MARKER);
      EXPECT_GE(hand.marker_id(), 0);
    }
    EXPECT_EQ(result->observed_token().left(), token.left());
    EXPECT_EQ(result->observed_token().right(), token.right());
    ASSERT_GE(result->markers_size(), 1);
    const v1::MarkerDetection& marker = result->markers(0);
    EXPECT_FALSE(marker.label().empty());
    EXPECT_EQ(marker.corners_size(), 4);
    // 80 px of a 0.1 m marker at f = 500 px: 0.625 m away.
    if (marker.has_position_m()) {
      EXPECT_NEAR(marker.position_m().z(), 0.625, 0.03);
      ++pose_reported;
    }
  }
  EXPECT_TRUE((*stream)->Finish().ok());
  EXPECT_GT(pose_reported, 100);
  EXPECT_THAT(texts, ElementsAre("STOP HOVER 50s GO", "CONTD SNAP 20s GO",
                                 "CONTD PARAM 3 DECREASE GO", "STOP EXEC 1 GO",
                                 "STOP EXEC 2 AND SNAP GO",
                                 "STOP SNAP 50s AND FOLLOW GO"));
}

INSTANTIATE_TEST_SUITE_P(Modes, MarkerSessionTest,
                         ::testing::Values(v1::MARKER_MODE_MARKERS_ONLY,
                                           v1::MARKER_MODE_BOTH),
                         [](const auto& param_info) {
                           return v1::MarkerMode_Name(param_info.param);
                         });

TEST_F(MarkerSessionTest, TheSixInstructionsDecodeFromRenderedCards) {
  // gestures.md's six, as the sim's signer spells them (a bare number is
  // NUM n, or PARAM's value after PARAM), and what they decode to.
  const std::vector<std::pair<std::string, std::string>> six = {
      {"STOP HOVER 5 GO", "STOP HOVER 50s GO"},
      {"CONTD SNAP 2 GO", "CONTD SNAP 20s GO"},
      {"CONTD PARAM 3 DECREASE GO", "CONTD PARAM 3 DECREASE GO"},
      {"STOP EXEC 1 GO", "STOP EXEC 1 GO"},
      {"STOP EXEC 2 AND SNAP GO", "STOP EXEC 2 AND SNAP GO"},
      {"STOP SNAP 5 AND FOLLOW GO", "STOP SNAP 50s AND FOLLOW GO"}};
  v1::OpenSession open;
  open.set_session_id("rendered-cards");
  open.mutable_pipelines()->set_diver_detector(v1::DIVER_DETECTOR_NONE);
  open.mutable_pipelines()->set_marker_mode(v1::MARKER_MODE_MARKERS_ONLY);
  // The pilot's hold: a card missed for a frame (the decoder's hold counts
  // consecutive frames) must not cost the token.
  open.mutable_decoder()->set_hold_frames(4);
  auto stream = client::SessionStream::Open(*stub_, open);
  ASSERT_TRUE(stream.ok()) << stream.status();
  std::vector<std::string> decoded;
  uint64_t sequence = 0;
  for (size_t i = 0; i < six.size(); ++i) {
    sim::Scenario scenario;
    scenario.set_name("cards");
    scenario.set_preset("pool");
    scenario.set_seed(100 + i);  // Not a test-split seed of the eval.
    scenario.set_frames(6 + 6 * 16);
    sim::Signer& signer = *scenario.add_signer();
    signer.set_distance_m(1);
    signer.set_instruction(six[i].first);
    signer.set_hold_frames(12);
    signer.set_transition_frames(4);
    signer.set_lead_in_frames(6);
    signer.set_cards("pair");
    auto simulation = sim::Simulation::Create(scenario);
    ASSERT_TRUE(simulation.ok()) << simulation.status();
    sim::Renderer renderer(simulation->intrinsics(), simulation->environment());
    for (int f = 0; f < simulation->frames(); ++f) {
      v1::Frame frame;
      frame.set_sequence(++sequence);
      frame.mutable_capture_time()->set_seconds(
          1'800'000'000 + static_cast<int64_t>(sequence / 10));
      frame.mutable_capture_time()->set_nanos(
          static_cast<int32_t>(sequence % 10) * 100'000'000);
      std::vector<uchar> jpeg;
      ASSERT_TRUE(cv::imencode(
          ".jpg", renderer.Render(simulation->At(f), f, nullptr), jpeg));
      frame.mutable_image()->set_encoding(v1::Image::JPEG);
      frame.mutable_image()->set_data(jpeg.data(), jpeg.size());
      auto result = (*stream)->Send(frame);
      ASSERT_TRUE(result.ok()) << result.status();
      ASSERT_EQ(result->status().code(), 0) << result->status().message();
      if (result->has_instruction()) {
        decoded.push_back(result->instruction().text());
      }
    }
  }
  EXPECT_TRUE((*stream)->Finish().ok());
  std::vector<std::string> expected;
  for (const auto& [tokens, text] : six) expected.push_back(text);
  EXPECT_EQ(decoded, expected);
}

TEST_F(MarkerSessionTest, CardsOnlyWithAHandPipelineIsRefused) {
  v1::OpenSession open;
  open.set_session_id("contradiction");
  open.mutable_pipelines()->set_marker_mode(v1::MARKER_MODE_MARKERS_ONLY);
  open.mutable_pipelines()->set_gesture_recognizer(
      v1::GESTURE_RECOGNIZER_DETECTOR);
  auto stream = client::SessionStream::Open(*stub_, open);
  ASSERT_FALSE(stream.ok());
  EXPECT_EQ(stream.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(stream.status().message(),
              ::testing::HasSubstr("GESTURE_RECOGNIZER_DETECTOR does not run "
                                   "with MARKER_MODE_MARKERS_ONLY"));
}

TEST(MarkerSessionSettingsTest, ABadDeckStopsTheServerWithItsName) {
  const std::string path = testing::MakeTempDir() + "/deck.textproto";
  FILE* f = std::fopen(path.c_str(), "w");
  ASSERT_NE(f, nullptr);
  std::fputs("card { id: 5 gesture: OK } card { id: 5 gesture: TWO }\n", f);
  std::fclose(f);
  const testing::ExitResult exit = testing::RunDiverlinkdToExit(
      {"--listen=127.0.0.1:0", "--marker_deck=" + path}, absl::Seconds(30));
  EXPECT_NE(exit.exit_code, 0);
  EXPECT_THAT(exit.log, ::testing::HasSubstr("setting marker_deck: " + path +
                                             ": card 1: id 5 is used twice"));
}

}  // namespace
}  // namespace diverlink
