// SPDX-License-Identifier: Apache-2.0

#include "sim/simulation.h"

#include <algorithm>
#include <cmath>
#include <random>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "common/textproto.h"
#include "fsm/builtin_grammars.h"
#include "opencv2/aruco.hpp"
#include "perception/markers.h"

namespace diverlink::sim {
namespace {

constexpr float kDeg = static_cast<float>(M_PI) / 180.0f;

Eigen::Vector3f ToEigen(const Vec3& v) { return {v.x(), v.y(), v.z()}; }

std::optional<cv::Vec3f> GearColour(const std::string& name) {
  if (name == "black") return cv::Vec3f(0.04f, 0.04f, 0.04f);
  if (name == "blue") return cv::Vec3f(0.55f, 0.25f, 0.08f);
  if (name == "yellow") return cv::Vec3f(0.05f, 0.75f, 0.85f);
  if (name == "white") return cv::Vec3f(0.85f, 0.85f, 0.85f);
  return std::nullopt;
}

// The built-in deck, parsed once.
absl::StatusOr<std::shared_ptr<const perception::MarkerCardDeck>> Deck() {
  static const auto* deck =
      new absl::StatusOr<std::shared_ptr<const perception::MarkerCardDeck>>(
          perception::MarkerCardDeck::Builtin());
  return *deck;
}

// The deck's card showing `pair` (a pair card), or `gesture` (a one-hand
// card), with its marker's cells.
absl::StatusOr<HeldCard> FindCard(const perception::MarkerCardDeck& deck,
                                  std::optional<fsm::GesturePair> pair,
                                  fsm::Gesture gesture) {
  const perception::MarkerCard* c =
      pair ? deck.FindPairCard(*pair) : deck.FindHandCard(gesture);
  if (c != nullptr) {
    HeldCard card;
    card.marker_id = c->id();
    const int cells = deck.dictionary()->markerSize + 2;
    cv::aruco::drawMarker(deck.dictionary(), c->id(), cells, card.pattern, 1);
    return card;
  }
  return absl::NotFoundError(
      absl::StrCat("the built-in marker deck has no ",
                   pair ? "pair card for {" : "card for ",
                   pair ? absl::StrCat(fsm::GestureName(pair->left), ",",
                                       fsm::GestureName(pair->right), "}")
                        : fsm::GestureName(gesture)));
}

}  // namespace

absl::StatusOr<std::vector<std::pair<std::string, fsm::GesturePair>>>
InstructionTokens(const std::string& instruction) {
  auto grammar = fsm::LoadBuiltinGrammar("default");
  if (!grammar.ok()) return grammar.status();
  const fsm::Grammar& g = **grammar;
  auto find = [&g](const std::string& name, int value) -> std::optional<int> {
    for (int t = 0; t < g.token_count(); ++t) {
      if (g.token(t).name == name && g.token(t).value == value) return t;
    }
    return std::nullopt;
  };
  std::vector<std::pair<std::string, fsm::GesturePair>> out;
  std::vector<std::string> words =
      absl::StrSplit(instruction, ' ', absl::SkipEmpty());
  for (size_t i = 0; i < words.size(); ++i) {
    std::string name = words[i];
    int value = fsm::Grammar::kNone;
    int number;
    if (absl::SimpleAtoi(name, &number)) {
      name = "NUM";
      value = number;
    } else if (!find(name, fsm::Grammar::kNone) && i + 1 < words.size() &&
               absl::SimpleAtoi(words[i + 1], &number)) {
      value = number;  // A valued token followed by its value: "PARAM 3".
      ++i;
    }
    const std::optional<int> token = find(name, value);
    if (!token) {
      return absl::InvalidArgumentError(absl::StrCat(
          "instruction \"", instruction, "\": no token ", name,
          value == fsm::Grammar::kNone ? "" : absl::StrCat(" ", value),
          " in the default grammar"));
    }
    out.emplace_back(
        value == fsm::Grammar::kNone ? name : absl::StrCat(name, " ", value),
        g.token(*token).pair);
  }
  return out;
}

absl::StatusOr<Scenario> Simulation::LoadScenario(const std::string& path) {
  Scenario scenario;
  if (absl::Status s = ReadTextProtoFile(path, scenario); !s.ok()) return s;
  return scenario;
}

absl::StatusOr<Simulation> Simulation::Create(const Scenario& in) {
  Simulation s;
  s.scenario_ = in;
  Scenario& sc = s.scenario_;
  if (sc.frames() == 0) sc.set_frames(100);
  if (sc.fps() == 0) sc.set_fps(10);
  if (sc.width() == 0) sc.set_width(640);
  if (sc.height() == 0) sc.set_height(480);
  if (sc.frames() < 0 || sc.fps() < 0 || sc.width() < 16 || sc.height() < 16 ||
      sc.width() > 4096 || sc.height() > 4096) {
    return absl::InvalidArgumentError(
        "scenario: frames and fps must be positive and the size 16-4096 "
        "pixels");
  }
  auto preset = PresetFromName(sc.preset().empty() ? "pool" : sc.preset());
  if (!preset.ok()) return preset.status();
  s.env_ = MakeEnvironment(*preset, sc.seed());
  const float fov = sc.camera().horizontal_fov_deg() > 0
                        ? sc.camera().horizontal_fov_deg()
                        : 70;
  s.k_ = Intrinsics::FromFov(sc.width(), sc.height(), fov);
  if (sc.camera().has_position()) {
    s.camera_.position = ToEigen(sc.camera().position());
  } else {
    s.camera_.position =
        Eigen::Vector3f(0, 0, -std::min(1.5f, 0.6f * s.env_.floor_depth_m));
  }
  // Keep the camera in the water: between the floor and the surface.
  s.camera_.position.z() =
      std::clamp(s.camera_.position.z(), -s.env_.floor_depth_m + 0.2f, -0.2f);
  s.camera_.rotation = CameraPose::LookRotation(sc.camera().yaw_deg() * kDeg,
                                                sc.camera().pitch_deg() * kDeg,
                                                sc.camera().roll_deg() * kDeg);

  std::mt19937_64 rng(sc.seed() * 0x9e3779b97f4a7c15ull + 101);
  auto uniform = [&rng](float lo, float hi) {
    return std::uniform_real_distribution<float>(lo, hi)(rng);
  };
  int next_id = 0;
  for (const Swimmer& sw : sc.swimmer()) {
    SwimmerPlan p;
    p.diver.id = next_id++;
    p.diver.look = RandomDiverLook(rng());
    if (auto c = GearColour(sw.fins())) p.diver.look.fins = *c;
    if (auto c = GearColour(sw.suit())) p.diver.look.suit = *c;
    if (!sw.fins().empty() && !GearColour(sw.fins())) {
      return absl::InvalidArgumentError(
          absl::StrCat("swimmer.fins: unknown colour \"", sw.fins(), "\""));
    }
    p.diver.kick_hz = sw.kick_hz() > 0 ? sw.kick_hz() : uniform(1.0f, 2.0f);
    p.diver.kick_amplitude = uniform(0.28f, 0.42f);
    p.diver.kick_phase = uniform(0, 2 * static_cast<float>(M_PI));
    p.start = ToEigen(sw.start());
    p.start.z() = std::clamp(p.start.z(), -s.env_.floor_depth_m + 0.4f, -0.3f);
    p.heading = sw.heading_deg() * kDeg;
    p.speed = sw.speed_mps() > 0 ? sw.speed_mps() : 0.4f;
    p.path = sw.path();
    p.curve_rate = uniform(0.15f, 0.4f) * (uniform(0, 1) < 0.5f ? -1.0f : 1.0f);
    const int seconds = static_cast<int>(std::ceil(sc.frames() / sc.fps())) + 1;
    for (int i = 0; i < seconds; ++i) p.walk.push_back(uniform(-0.5f, 0.5f));
    s.swimmers_.push_back(std::move(p));
  }
  // Set after the signers' scripts are made (scripts_ order).
  std::vector<int> signing_swimmers;
  for (int i = 0; i < sc.swimmer_size(); ++i) {
    if (sc.swimmer(i).has_signs()) signing_swimmers.push_back(i);
  }
  for (const Signer& si : sc.signer()) {
    auto tokens = InstructionTokens(si.instruction());
    if (!tokens.ok()) return tokens.status();
    SignerPlan p;
    p.diver.id = next_id++;
    p.diver.look = RandomDiverLook(rng());
    p.diver.look.gloves = si.gloves();
    p.diver.pitch = static_cast<float>(M_PI) / 2;
    const float distance = si.distance_m() > 0 ? si.distance_m() : 2.0f;
    // Upright in front of the camera, facing it; the hands at camera height.
    const Eigen::Vector3f forward = s.camera_.rotation.col(2);
    const Eigen::Vector3f right = s.camera_.rotation.col(0);
    Eigen::Vector3f hip =
        s.camera_.position + distance * forward + si.lateral_m() * right;
    hip.z() += si.height_m() - 0.5f;
    p.diver.hip = hip;
    // Facing the camera: the body's forward (heading) is the camera's backward.
    p.diver.heading = std::atan2(forward.x(), -forward.y());
    p.diver.kick_hz = uniform(0.3f, 0.8f);
    p.diver.kick_amplitude = 0.08f;
    p.jitter = si.jitter() > 0 ? si.jitter() : 0.3f;
    std::vector<ScriptedToken> script;
    const int hold = si.hold_frames() > 0 ? si.hold_frames() : 12;
    const int gap = si.transition_frames() > 0 ? si.transition_frames() : 4;
    int frame = si.lead_in_frames();
    for (const auto& [name, pair] : *tokens) {
      script.push_back({name, pair, frame, frame + hold - 1});
      frame += hold + gap;
    }
    auto cards = MakeCardPlan(si.cards(), si.card_size_m(), script);
    if (!cards.ok()) {
      return absl::Status(cards.status().code(),
                          absl::StrCat("signer: ", cards.status().message()));
    }
    p.cards = *std::move(cards);
    s.scripts_.push_back(std::move(script));
    s.signers_.push_back(std::move(p));
  }
  for (int i : signing_swimmers) {
    const SwimmerSigns& signs = sc.swimmer(i).signs();
    auto tokens = InstructionTokens(signs.instruction());
    if (!tokens.ok()) return tokens.status();
    if (signs.after_s() < 0 || signs.turn_s() < 0) {
      return absl::InvalidArgumentError(
          "swimmer.signs: after_s and turn_s must not be negative");
    }
    SwimmerPlan& p = s.swimmers_[static_cast<size_t>(i)];
    p.stop_s = signs.after_s();
    p.turn_s = signs.turn_s() > 0 ? signs.turn_s() : 3.0f;
    p.approach_m = std::max(0.0f, signs.approach_m());
    p.jitter = signs.jitter() > 0 ? signs.jitter() : 0.3f;
    p.script = static_cast<int>(s.scripts_.size());
    const int hold = signs.hold_frames() > 0 ? signs.hold_frames() : 12;
    const int gap =
        signs.transition_frames() > 0 ? signs.transition_frames() : 4;
    int frame = static_cast<int>(std::ceil((*p.stop_s + p.turn_s) * sc.fps()));
    std::vector<ScriptedToken> script;
    for (const auto& [name, pair] : *tokens) {
      script.push_back({name, pair, frame, frame + hold - 1});
      frame += hold + gap;
    }
    auto cards = MakeCardPlan(signs.cards(), signs.card_size_m(), script);
    if (!cards.ok()) {
      return absl::Status(
          cards.status().code(),
          absl::StrCat("swimmer.signs: ", cards.status().message()));
    }
    p.cards = *std::move(cards);
    s.scripts_.push_back(std::move(script));
  }
  for (const RobotSpec& r : sc.robot()) {
    Robot robot;
    robot.id = next_id++;
    robot.centre = ToEigen(r.start());
    robot.heading = r.heading_deg() * kDeg;
    s.robots_.push_back(robot);
    s.robot_speeds_.push_back(r.speed_mps() > 0 ? r.speed_mps() : 0.3f);
  }
  const Eigen::Vector3f school =
      s.camera_.position + uniform(3, 7) * s.camera_.rotation.col(2) +
      Eigen::Vector3f(uniform(-2, 2), 0, uniform(-0.5f, 0.5f));
  const float school_heading = uniform(0, 2 * static_cast<float>(M_PI));
  for (int i = 0; i < sc.fish(); ++i) {
    Fish f;
    f.centre =
        school + Eigen::Vector3f(uniform(-0.8f, 0.8f), uniform(-0.8f, 0.8f),
                                 uniform(-0.4f, 0.4f));
    f.heading = school_heading + uniform(-0.2f, 0.2f);
    f.length_m = uniform(0.12f, 0.3f);
    f.tail_phase = uniform(0, 6.28f);
    const float grey = uniform(0.4f, 0.8f);
    f.colour = uniform(0, 1) < 0.3f ? cv::Vec3f(0.1f, 0.4f, 0.8f)
                                    : cv::Vec3f::all(grey);
    s.fish_.push_back(f);
  }
  for (const FlickerSpec& f : sc.flicker()) {
    Flicker fl;
    fl.centre = ToEigen(f.position());
    fl.frequency_hz = f.frequency_hz();
    fl.size_m = f.size_m() > 0 ? f.size_m() : 0.3f;
    fl.phase = uniform(0, 6.28f);
    s.flickers_.push_back(fl);
  }
  return s;
}

void Simulation::Swim(const SwimmerPlan& p, float seconds, Eigen::Vector3f& pos,
                      float& heading) {
  // Integrate the heading over time per path kind.
  heading = p.heading;
  pos = p.start;
  const int steps = std::max(1, static_cast<int>(seconds * 10));
  const float dt = seconds / static_cast<float>(steps);
  for (int i = 0; i < steps; ++i) {
    const float ti = (static_cast<float>(i) + 0.5f) * dt;
    float rate = 0;
    switch (p.path) {
      case PATH_S_CURVE:
        rate = p.curve_rate * 2.0f * std::cos(0.5f * ti);
        break;
      case PATH_TURNING:
        rate = p.curve_rate;
        break;
      case PATH_RANDOM_WALK:
        rate = p.walk[std::min(p.walk.size() - 1, static_cast<size_t>(ti))];
        break;
      default:
        break;
    }
    heading += rate * dt;
    pos += p.speed * dt *
           Eigen::Vector3f(-std::sin(heading), std::cos(heading), 0);
  }
}

bool Simulation::Sign(const std::vector<ScriptedToken>& script, int frame,
                      float jitter, uint64_t seed, Diver& d) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> u(-1, 1);
  d.hand_roll = jitter * 0.35f * u(rng);
  d.hand_yaw = jitter * 0.5f * u(rng);
  d.transition = true;
  for (const ScriptedToken& tok : script) {
    if (frame >= tok.first_frame && frame <= tok.last_frame) {
      d.left_gesture = tok.pair.left;
      d.right_gesture = tok.pair.right;
      d.transition = false;
      return true;
    }
  }
  // Between tokens the hands move through random shapes or drop.
  if (u(rng) > 0.0f) {
    d.left_gesture = static_cast<fsm::Gesture>(
        std::uniform_int_distribution<int>(0, 9)(rng));
    d.right_gesture = static_cast<fsm::Gesture>(
        std::uniform_int_distribution<int>(0, 9)(rng));
    d.hand_roll *= 3.0f;
  }
  return script.empty() || frame <= script.back().last_frame;
}

absl::StatusOr<Simulation::CardPlan> Simulation::MakeCardPlan(
    const std::string& mode, float card_size_m,
    const std::vector<ScriptedToken>& script) {
  CardPlan plan;
  if (mode.empty()) return plan;
  if (mode != "pair" && mode != "hands") {
    return absl::InvalidArgumentError(absl::StrCat(
        "cards: \"pair\", \"hands\" or empty, not \"", mode, "\""));
  }
  auto deck = Deck();
  if (!deck.ok()) return deck.status();
  plan.enabled = true;
  plan.marker_size_m = (*deck)->proto().marker_size_m();
  if (card_size_m < 0 ||
      (card_size_m > 0 && card_size_m < plan.marker_size_m)) {
    return absl::InvalidArgumentError(
        absl::StrCat("card_size_m: ", card_size_m, " cannot hold the deck's ",
                     plan.marker_size_m, " m marker"));
  }
  plan.card_size_m = card_size_m > 0 ? card_size_m : 1.4f * plan.marker_size_m;
  for (const ScriptedToken& t : script) {
    std::vector<HeldCard> cards;
    if (mode == "pair") {
      auto card = FindCard(**deck, t.pair, fsm::Gesture::kZero);
      if (!card.ok()) return card.status();
      cards.push_back(*std::move(card));
    } else {
      // The image's left first: the diver's right hand.
      for (const auto& [gesture, hold] :
           {std::make_pair(t.pair.right, HeldCard::Hold::kRight),
            std::make_pair(t.pair.left, HeldCard::Hold::kLeft)}) {
        auto card = FindCard(**deck, std::nullopt, gesture);
        if (!card.ok()) return card.status();
        card->hold = hold;
        cards.push_back(*std::move(card));
      }
    }
    plan.per_token.push_back(std::move(cards));
  }
  return plan;
}

void Simulation::ShowCards(const CardPlan& plan,
                           const std::vector<ScriptedToken>& script, int frame,
                           uint64_t seed, Diver& d) {
  if (!plan.enabled || script.empty()) return;
  d.card_mode = true;
  d.card_size_m = plan.card_size_m;
  d.marker_size_m = plan.marker_size_m;
  d.cards.clear();
  // The token held now, else the last one before (or the first).
  size_t token = 0;
  for (size_t i = 0; i < script.size(); ++i) {
    if (frame >= script[i].first_frame) token = i;
  }
  if (!d.transition) {
    d.cards = plan.per_token[token];
    return;
  }
  // Sign left the hands empty: the cards are lowered with the arms.
  if (!d.left_gesture) return;
  // Else they are being swapped: turned away, the blank back towards the
  // camera at 17-46 degrees off its axis, so that with the hands' yaw
  // jitter (up to 0.3 rad) and a signer up to ~22 degrees off the camera's
  // axis the face never shows (a grazing face would be a marker the truth
  // of a transition frame does not list).
  std::mt19937_64 rng(seed ^ 0x2545f4914f6cdd1dull);
  std::uniform_real_distribution<float> u(0.3f, 0.8f);
  const float away = static_cast<float>(M_PI) - u(rng);
  const float sign = std::uniform_int_distribution<int>(0, 1)(rng) ? 1 : -1;
  d.cards = plan.per_token[token];
  for (HeldCard& c : d.cards) c.turn = sign * away;
}

WorldState Simulation::At(int frame, const CameraPose& camera) const {
  WorldState w;
  const double t = frame / scenario_.fps();
  const float tf = static_cast<float>(t);
  w.time_s = t;
  w.camera = camera;
  for (size_t i = 0; i < swimmers_.size(); ++i) {
    const SwimmerPlan& p = swimmers_[i];
    Diver d = p.diver;
    Swim(p, p.stop_s ? std::min(tf, *p.stop_s) : tf, d.hip, d.heading);
    d.kick_phase =
        p.diver.kick_phase + 2.0f * static_cast<float>(M_PI) * d.kick_hz * tf;
    if (p.stop_s && tf > *p.stop_s) {
      // Turn to face the camera and rise upright, then sign, sculling
      // gently in place.
      const float turned = std::min(1.0f, (tf - *p.stop_s) / p.turn_s);
      const float ease = turned * turned * (3 - 2 * turned);
      if (p.approach_m > 0) {
        Eigen::Vector3f across = camera.position - d.hip;
        across.z() = 0;
        const float distance = across.norm();
        if (distance > p.approach_m) {
          d.hip += ease * (distance - p.approach_m) / distance * across;
        }
      }
      const Eigen::Vector3f to_camera = camera.position - d.hip;
      const float facing = std::atan2(-to_camera.x(), to_camera.y());
      const float turn =
          std::remainder(facing - d.heading, 2.0f * static_cast<float>(M_PI));
      d.heading += ease * turn;
      d.pitch = ease * static_cast<float>(M_PI) / 2;
      d.kick_amplitude += ease * (0.08f - d.kick_amplitude);
      d.hip += Eigen::Vector3f(0.05f * std::sin(0.7f * tf), 0,
                               0.04f * std::sin(0.5f * tf + 1));
      const std::vector<ScriptedToken>& script =
          scripts_[static_cast<size_t>(p.script)];
      const uint64_t seed =
          scenario_.seed() * 37 + static_cast<uint64_t>(frame) * 11 + i;
      if (turned >= 1) {
        if (!Sign(script, frame, p.jitter, seed, d)) {
          d.left_gesture.reset();  // Done signing: arms relaxed.
          d.right_gesture.reset();
          d.transition = false;
        } else {
          ShowCards(p.cards, script, frame, seed, d);
        }
      }
    }
    w.divers.push_back(d);
  }
  for (size_t i = 0; i < signers_.size(); ++i) {
    const SignerPlan& p = signers_[i];
    Diver d = p.diver;
    d.kick_phase = 2.0f * static_cast<float>(M_PI) * d.kick_hz * tf;
    // Slow sway and hand jitter, deterministic in the frame.
    d.hip += Eigen::Vector3f(0.05f * std::sin(0.7f * tf), 0,
                             0.04f * std::sin(0.5f * tf + 1));
    const uint64_t seed =
        scenario_.seed() * 31 + static_cast<uint64_t>(frame) * 7 + i;
    Sign(scripts_[i], frame, p.jitter, seed, d);
    ShowCards(p.cards, scripts_[i], frame, seed, d);
    w.divers.push_back(d);
  }
  for (size_t i = 0; i < robots_.size(); ++i) {
    Robot r = robots_[i];
    r.centre += robot_speeds_[i] * tf *
                Eigen::Vector3f(-std::sin(r.heading), std::cos(r.heading), 0);
    r.fin_phase = 2.0f * static_cast<float>(M_PI) * 2.5f * tf;
    w.robots.push_back(r);
  }
  for (const Fish& f0 : fish_) {
    Fish f = f0;
    f.centre += 0.3f * tf *
                Eigen::Vector3f(-std::sin(f.heading), std::cos(f.heading), 0);
    f.tail_phase += 2.0f * static_cast<float>(M_PI) * 3.0f * tf;
    w.fish.push_back(f);
  }
  for (const Flicker& f0 : flickers_) {
    Flicker f = f0;
    if (f.frequency_hz == 0) {
      // A non-periodic drifting blob.
      f.centre += Eigen::Vector3f(0.2f * std::sin(0.31f * tf + f.phase), 0,
                                  0.15f * std::sin(0.17f * tf));
    }
    w.flickers.push_back(f);
  }
  return w;
}

}  // namespace diverlink::sim
