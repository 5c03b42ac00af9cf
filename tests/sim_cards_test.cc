// SPDX-License-Identifier: Apache-2.0
//
// The sim's marker cards (Signer.cards): rendered cards are read by the
// perception's marker decoder where the truth says they are, one-hand cards
// land on the right hands, transitions show none, and renders repeat.

#include <string>
#include <vector>

#include "gtest/gtest.h"
#include "perception/markers.h"
#include "sim/renderer.h"
#include "sim/simulation.h"

namespace diverlink::sim {
namespace {

using fsm::Gesture;

constexpr char kScenario[] =
    DIVERLINK_SOURCE_DIR "/config/scenarios/cards-stop-hover.textproto";

std::shared_ptr<const perception::MarkerCardDeck> Deck() {
  auto deck = perception::MarkerCardDeck::Builtin();
  EXPECT_TRUE(deck.ok()) << deck.status();
  return deck.ok() ? *deck : nullptr;
}

struct Rendered {
  cv::Mat image;
  FrameTruth truth;
};

Rendered RenderFrame(const Scenario& scenario, int frame) {
  auto simulation = Simulation::Create(scenario);
  EXPECT_TRUE(simulation.ok()) << simulation.status();
  if (!simulation.ok()) return {};
  Renderer renderer(simulation->intrinsics(), simulation->environment());
  Rendered r;
  r.image = renderer.Render(simulation->At(frame), frame, &r.truth);
  return r;
}

Scenario LoadExample() {
  auto scenario = Simulation::LoadScenario(kScenario);
  EXPECT_TRUE(scenario.ok()) << scenario.status();
  return scenario.ok() ? *scenario : Scenario();
}

TEST(SimCardsTest, PairCardAt2mInThePoolIsReadAtItsTruthCorners) {
  const Scenario scenario = LoadExample();
  const auto deck = Deck();
  // STOP is held over frames 6-17 (lead-in 6, hold 12). A 0.1 m marker at
  // 2 m is only ~23 px wide (under 3 px a cell), blurred and noisy, so not
  // every frame reads (8 of 12 when written); at least half must, and
  // every read must sit on the truth.
  int detected = 0, shown = 0;
  for (int frame = 6; frame <= 17; ++frame) {
    const Rendered r = RenderFrame(scenario, frame);
    ASSERT_EQ(r.truth.cards.size(), 1u) << "frame " << frame;
    const CardTruth& card = r.truth.cards[0];
    EXPECT_EQ(card.marker_id, 0);  // The deck's STOP card.
    EXPECT_EQ(card.hold, HeldCard::Hold::kBoth);
    EXPECT_TRUE(card.visible);
    ASSERT_FALSE(r.truth.divers.empty());
    EXPECT_FALSE(r.truth.divers[0].transition);
    EXPECT_TRUE(r.truth.hands.empty());  // The hands hold, not sign.
    ++shown;

    const auto found = perception::DetectMarkers(r.image, *deck);
    ASSERT_LE(found.size(), 1u) << "frame " << frame;
    if (found.empty()) continue;
    ++detected;
    EXPECT_EQ(found[0].id, 0);
    for (int i = 0; i < 4; ++i) {
      EXPECT_NEAR(found[0].corners[i].x, card.corners[i].x, 3.0)
          << "frame " << frame << " corner " << i;
      EXPECT_NEAR(found[0].corners[i].y, card.corners[i].y, 3.0)
          << "frame " << frame << " corner " << i;
    }
    // About 0.1 m at 2 m through a 70-degree lens: 20-25 px, not a dot.
    EXPECT_GT(found[0].side_px, 15);
    EXPECT_LT(found[0].side_px, 35);
  }
  EXPECT_GE(detected * 2, shown) << detected << " / " << shown;
}

TEST(SimCardsTest, EveryTokenShowsItsOwnPairCard) {
  const Scenario scenario = LoadExample();
  auto simulation = Simulation::Create(scenario);
  ASSERT_TRUE(simulation.ok()) << simulation.status();
  const auto deck = Deck();
  ASSERT_EQ(simulation->scripts().size(), 1u);
  for (const ScriptedToken& t : simulation->scripts()[0]) {
    const int frame = (t.first_frame + t.last_frame) / 2;
    const Rendered r = RenderFrame(scenario, frame);
    ASSERT_EQ(r.truth.cards.size(), 1u) << t.name;
    const perception::MarkerCard* card = deck->Find(r.truth.cards[0].marker_id);
    ASSERT_NE(card, nullptr) << t.name;
    ASSERT_TRUE(card->has_pair()) << t.name;
    EXPECT_EQ(static_cast<int>(card->pair().left()),
              static_cast<int>(t.pair.left))
        << t.name;
    EXPECT_EQ(static_cast<int>(card->pair().right()),
              static_cast<int>(t.pair.right))
        << t.name;
    perception::MarkerGestureRecognizer recognizer(deck, std::nullopt);
    auto hands = recognizer.Recognize(r.image, absl::UnixEpoch());
    ASSERT_TRUE(hands.ok()) << hands.status();
    const auto token = perception::TokenOf(*hands);
    ASSERT_TRUE(token.has_value()) << t.name;
    EXPECT_EQ(token->left, t.pair.left) << t.name;
    EXPECT_EQ(token->right, t.pair.right) << t.name;
  }
}

TEST(SimCardsTest, OneHandCardsReadAsTheDiversOwnHands) {
  Scenario scenario;
  scenario.set_preset("pool");
  scenario.set_seed(11);
  scenario.set_frames(20);
  Signer* signer = scenario.add_signer();
  signer->set_distance_m(1.5f);
  // LEFT is {zero, left}: a swap of the sides reads {left, zero}.
  signer->set_instruction("STOP LEFT GO");
  signer->set_hold_frames(8);
  signer->set_transition_frames(4);
  signer->set_cards("hands");
  const int frame = 8 + 4 + 4;  // Mid LEFT.
  const Rendered r = RenderFrame(scenario, frame);
  ASSERT_EQ(r.truth.cards.size(), 2u);
  const CardTruth* left = nullptr;
  const CardTruth* right = nullptr;
  for (const CardTruth& c : r.truth.cards) {
    EXPECT_TRUE(c.visible);
    (c.hold == HeldCard::Hold::kLeft ? left : right) = &c;
  }
  ASSERT_TRUE(left != nullptr && right != nullptr);
  // The diver's left hand is on the image's right.
  EXPECT_GT(left->corners[0].x, right->corners[0].x);
  const auto deck = Deck();
  EXPECT_EQ(deck->Find(left->marker_id)->gesture(), grammar::ZERO);
  EXPECT_EQ(deck->Find(right->marker_id)->gesture(), grammar::LEFT);

  perception::MarkerGestureRecognizer recognizer(deck, std::nullopt);
  auto hands = recognizer.Recognize(r.image, absl::UnixEpoch());
  ASSERT_TRUE(hands.ok()) << hands.status();
  ASSERT_EQ(hands->size(), 2u);
  for (const perception::HandDetection& h : *hands) {
    ASSERT_TRUE(h.marker_id.has_value());
    if (h.side == perception::HandSide::kLeft) {
      EXPECT_EQ(*h.marker_id, left->marker_id);
      EXPECT_EQ(h.gesture, Gesture::kZero);
    } else {
      EXPECT_EQ(*h.marker_id, right->marker_id);
      EXPECT_EQ(h.gesture, Gesture::kLeft);
    }
  }
  const auto token = perception::TokenOf(*hands);
  ASSERT_TRUE(token.has_value());
  EXPECT_EQ(token->left, Gesture::kZero);
  EXPECT_EQ(token->right, Gesture::kLeft);
}

TEST(SimCardsTest, TransitionFramesShowNoCard) {
  const Scenario scenario = LoadExample();
  const auto deck = Deck();
  // Between STOP (6-17) and HOVER (22-33), and after GO.
  for (int frame : {18, 19, 20, 21, 69}) {
    const Rendered r = RenderFrame(scenario, frame);
    ASSERT_FALSE(r.truth.divers.empty());
    EXPECT_TRUE(r.truth.divers[0].transition) << "frame " << frame;
    EXPECT_TRUE(r.truth.cards.empty()) << "frame " << frame;
    EXPECT_TRUE(perception::DetectMarkers(r.image, *deck).empty())
        << "frame " << frame;
  }
}

TEST(SimCardsTest, SameSeedRendersTheSameFrame) {
  const Scenario scenario = LoadExample();
  const Rendered a = RenderFrame(scenario, 12);
  const Rendered b = RenderFrame(scenario, 12);
  ASSERT_FALSE(a.image.empty());
  EXPECT_EQ(cv::norm(a.image, b.image, cv::NORM_INF), 0);
  ASSERT_EQ(a.truth.cards.size(), b.truth.cards.size());
}

TEST(SimCardsTest, HandsSignWithoutCardMode) {
  Scenario scenario = LoadExample();
  scenario.mutable_signer(0)->clear_cards();
  const Rendered r = RenderFrame(scenario, 12);
  EXPECT_TRUE(r.truth.cards.empty());
  EXPECT_EQ(r.truth.hands.size(), 2u);
  EXPECT_TRUE(perception::DetectMarkers(r.image, *Deck()).empty());
}

TEST(SimCardsTest, ASwimmerWhoStopsToSignHoldsUpCardsToo) {
  Scenario scenario;
  scenario.set_preset("pool");
  scenario.set_seed(5);
  scenario.set_frames(30);
  Swimmer* swimmer = scenario.add_swimmer();
  swimmer->mutable_start()->set_y(2.5f);
  swimmer->mutable_start()->set_z(-1.5f);
  swimmer->set_heading_deg(90);
  SwimmerSigns* signs = swimmer->mutable_signs();
  signs->set_after_s(0.2f);
  signs->set_turn_s(0.5f);
  signs->set_instruction("STOP HOVER GO");
  signs->set_cards("pair");
  // Swimming, arms along the body: no card yet.
  EXPECT_TRUE(RenderFrame(scenario, 1).truth.cards.empty());
  auto simulation = Simulation::Create(scenario);
  ASSERT_TRUE(simulation.ok()) << simulation.status();
  const ScriptedToken& stop = simulation->scripts()[0][0];
  const Rendered r = RenderFrame(scenario, stop.first_frame + 2);
  ASSERT_EQ(r.truth.cards.size(), 1u);
  EXPECT_EQ(r.truth.cards[0].marker_id, 0);  // STOP.
  EXPECT_TRUE(r.truth.hands.empty());
}

TEST(SimCardsTest, BadCardModeOrSizeIsRefused) {
  Scenario scenario = LoadExample();
  scenario.mutable_signer(0)->set_cards("three");
  auto bad = Simulation::Create(scenario);
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(bad.status().message().find("three"), std::string::npos);
  scenario.mutable_signer(0)->set_cards("pair");
  scenario.mutable_signer(0)->set_card_size_m(0.05f);  // Below the marker.
  EXPECT_EQ(Simulation::Create(scenario).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace diverlink::sim
