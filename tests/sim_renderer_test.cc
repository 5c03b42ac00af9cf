// SPDX-License-Identifier: Apache-2.0
//
// The synthetic world: determinism, ground truth that matches the pixels,
// the mirror rule for hands, the flutter kick's frequency, every preset and
// actor, scripted signing, data set seed ranges, signers' instructions and
// scenario errors.

#include <cmath>
#include <complex>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <set>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "fsm/builtin_grammars.h"
#include "fsm/decoder.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "opencv2/imgcodecs.hpp"
#include "opencv2/imgproc.hpp"
#include "sim/dataset.h"
#include "sim/renderer.h"
#include "sim/simulation.h"
#include "tests/server_process.h"

namespace diverlink::sim {
namespace {

using ::testing::HasSubstr;

Scenario SwimmerScenario(const std::string& preset, uint64_t seed) {
  Scenario s;
  s.set_preset(preset);
  s.set_seed(seed);
  s.set_frames(40);
  s.set_fps(20);
  s.mutable_camera()->mutable_position()->set_z(-1.6f);
  s.mutable_camera()->set_pitch_deg(5);
  Swimmer* sw = s.add_swimmer();
  sw->mutable_start()->set_y(3.0f);
  sw->mutable_start()->set_z(-1.4f);
  sw->set_kick_hz(1.5f);
  sw->set_fins("yellow");
  return s;
}

Simulation MustCreate(const Scenario& s) {
  auto sim = Simulation::Create(s);
  EXPECT_TRUE(sim.ok()) << sim.status();
  return *std::move(sim);
}

TEST(SimRendererTest, SameSeedGivesTheSameFramesBitForBit) {
  const Simulation sim = MustCreate(SwimmerScenario("reef", 11));
  Renderer a(sim.intrinsics(), sim.environment());
  Renderer b(sim.intrinsics(), sim.environment());
  for (int f : {0, 7, 21}) {
    const cv::Mat x = a.Render(sim.At(f), f, nullptr);
    const cv::Mat y = b.Render(sim.At(f), f, nullptr);
    ASSERT_EQ(x.size(), y.size());
    EXPECT_EQ(cv::norm(x, y, cv::NORM_INF), 0) << "frame " << f;
  }
  const Simulation other = MustCreate(SwimmerScenario("reef", 12));
  Renderer c(other.intrinsics(), other.environment());
  EXPECT_GT(cv::norm(a.Render(sim.At(3), 3, nullptr),
                     c.Render(other.At(3), 3, nullptr), cv::NORM_L1),
            0);
}

TEST(SimRendererTest, MotionBlurStreaksTheFrameAndStaysDeterministic) {
  const Simulation sim = MustCreate(SwimmerScenario("pool", 11));
  Environment sharp = sim.environment();
  sharp.motion_blur_px = 0;
  sharp.sensor_noise = 0;
  sharp.jpeg_quality = 0;
  Environment shaken = sharp;
  shaken.motion_blur_px = 4;
  shaken.motion_blur_angle = 0;  // Horizontal.
  Renderer a(sim.intrinsics(), sharp), b(sim.intrinsics(), shaken),
      c(sim.intrinsics(), shaken);
  const cv::Mat x = a.Render(sim.At(5), 5, nullptr);
  const cv::Mat y = b.Render(sim.At(5), 5, nullptr);
  EXPECT_EQ(cv::norm(y, c.Render(sim.At(5), 5, nullptr), cv::NORM_INF), 0);
  // Horizontal streaks take energy out of horizontal gradients (L2: blur
  // keeps an edge's total variation but spreads it), more than vertical.
  cv::Mat dx_sharp, dx_blur, dy_blur;
  cv::Sobel(x, dx_sharp, CV_32F, 1, 0);
  cv::Sobel(y, dx_blur, CV_32F, 1, 0);
  cv::Sobel(y, dy_blur, CV_32F, 0, 1);
  cv::Mat dy_sharp;
  cv::Sobel(x, dy_sharp, CV_32F, 0, 1);
  const double x_kept =
      cv::norm(dx_blur, cv::NORM_L2SQR) / cv::norm(dx_sharp, cv::NORM_L2SQR);
  const double y_kept =
      cv::norm(dy_blur, cv::NORM_L2SQR) / cv::norm(dy_sharp, cv::NORM_L2SQR);
  EXPECT_LT(x_kept, 0.8);
  EXPECT_LT(x_kept, y_kept);
}

TEST(SimRendererTest, DiverTruthMatchesTheDrawnPixels) {
  for (const std::string preset : {"pool", "reef", "murky"}) {
    const Simulation sim = MustCreate(SwimmerScenario(preset, 3));
    Renderer renderer(sim.intrinsics(), sim.environment());
    // The same scene without the diver, to see that the diver shows.
    WorldState empty = sim.At(10);
    empty.divers.clear();
    const cv::Mat background = renderer.Render(empty, 10, nullptr);
    FrameTruth truth;
    const cv::Mat image = renderer.Render(sim.At(10), 10, &truth);
    ASSERT_EQ(truth.divers.size(), 1u) << preset;
    const DiverTruth& d = truth.divers[0];
    ASSERT_GT(d.box.area(), 0) << preset;
    const cv::Mat& labels = renderer.labels();
    cv::Mat mask = labels > 0;
    EXPECT_EQ(cv::boundingRect(mask), d.box) << preset;
    EXPECT_EQ(cv::countNonZero(mask), d.visible_pixels) << preset;
    const double fill = static_cast<double>(d.visible_pixels) / d.box.area();
    EXPECT_GT(fill, 0.1) << preset;
    EXPECT_LT(fill, 0.9) << preset;
    EXPECT_EQ(d.flipper_box & d.box, d.flipper_box) << preset;
    EXPECT_GT(d.flipper_box.area(), 0) << preset;
    EXPECT_FLOAT_EQ(d.in_frame_fraction, 1.0f) << preset;
    // Inside the mask the frame differs clearly from the empty scene.
    cv::Mat diff;
    cv::absdiff(image, background, diff);
    EXPECT_GT(cv::mean(diff, mask)[0] + cv::mean(diff, mask)[1] +
                  cv::mean(diff, mask)[2],
              15.0)
        << preset;
  }
}

TEST(SimRendererTest, FlipperBoxMovesAtTheKickFrequency) {
  Scenario s = SwimmerScenario("pool", 5);
  s.set_frames(80);
  s.set_fps(20);
  s.mutable_swimmer(0)->set_speed_mps(0.05f);
  const Simulation sim = MustCreate(s);
  Renderer renderer(sim.intrinsics(), sim.environment());
  std::vector<double> centre_y;
  for (int f = 0; f < sim.frames(); ++f) {
    FrameTruth truth;
    renderer.Render(sim.At(f), f, &truth);
    const cv::Rect& fb = truth.divers[0].flipper_box;
    ASSERT_GT(fb.area(), 0);
    centre_y.push_back(fb.y + 0.5 * fb.height);
  }
  // The strongest frequency of the fins' vertical motion is the kick.
  double mean = 0;
  for (double v : centre_y) mean += v / static_cast<double>(centre_y.size());
  double best_hz = 0, best = 0;
  const double n = static_cast<double>(centre_y.size());
  for (int bin = 1; bin < static_cast<int>(n / 2); ++bin) {
    std::complex<double> sum = 0;
    for (size_t i = 0; i < centre_y.size(); ++i) {
      sum += (centre_y[i] - mean) *
             std::polar(1.0, -2 * M_PI * bin * static_cast<double>(i) / n);
    }
    if (std::abs(sum) > best) {
      best = std::abs(sum);
      best_hz = bin * sim.fps() / n;
    }
  }
  // Fins kick in opposition, so the box of both moves at one or two times
  // the kick frequency.
  EXPECT_TRUE(std::abs(best_hz - 1.5) <= 0.25 ||
              std::abs(best_hz - 3.0) <= 0.25)
      << best_hz;
}

TEST(SimRendererTest, HandsFollowTheMirrorRule) {
  Scenario s;
  s.set_preset("pool");
  s.set_seed(9);
  s.set_frames(40);
  Signer* signer = s.add_signer();
  signer->set_distance_m(1.5f);
  signer->set_instruction("STOP HOVER GO");
  signer->set_hold_frames(10);
  signer->set_transition_frames(3);
  const Simulation sim = MustCreate(s);
  Renderer renderer(sim.intrinsics(), sim.environment());
  FrameTruth truth;
  renderer.Render(sim.At(5), 5, &truth);  // Holding STOP {0, 0}.
  ASSERT_EQ(truth.hands.size(), 2u);
  const HandTruth* left = nullptr;
  const HandTruth* right = nullptr;
  for (const HandTruth& h : truth.hands) (h.right_hand ? right : left) = &h;
  ASSERT_TRUE(left && right);
  // Facing the camera, the diver's left hand is on the image's right.
  EXPECT_GT(left->box.x, right->box.x + right->box.width / 2);
  EXPECT_EQ(left->gesture, fsm::Gesture::kZero);
  ASSERT_TRUE(truth.divers[0].left_gesture.has_value());
  EXPECT_FALSE(truth.divers[0].transition);
  // Hands are part of the diver's box.
  EXPECT_EQ(left->box & truth.divers[0].box, left->box);
}

TEST(SimRendererTest, SignerScriptHoldsEachTokenAndMarksTransitions) {
  Scenario s;
  s.set_seed(4);
  s.set_frames(60);
  Signer* signer = s.add_signer();
  signer->set_instruction("STOP HOVER 5 GO");
  signer->set_hold_frames(8);
  signer->set_transition_frames(3);
  signer->set_lead_in_frames(2);
  const Simulation sim = MustCreate(s);
  ASSERT_EQ(sim.scripts().size(), 1u);
  const std::vector<ScriptedToken>& script = sim.scripts()[0];
  ASSERT_EQ(script.size(), 4u);
  EXPECT_EQ(script[2].name, "NUM 5");
  EXPECT_EQ(script[2].pair.left, fsm::Gesture::kOk);
  EXPECT_EQ(script[2].pair.right, fsm::Gesture::kFive);
  EXPECT_EQ(script[0].first_frame, 2);
  EXPECT_EQ(script[1].first_frame, 2 + 8 + 3);
  for (int f = 0; f < sim.frames(); ++f) {
    // At() returns the world by value: keep it alive while reading it
    // (AddressSanitizer found the reference dangling).
    const WorldState world = sim.At(f);
    const Diver& d = world.divers[0];
    bool held = false;
    for (const ScriptedToken& t : script) {
      if (f >= t.first_frame && f <= t.last_frame) {
        held = true;
        EXPECT_EQ(d.left_gesture, t.pair.left) << f;
        EXPECT_EQ(d.right_gesture, t.pair.right) << f;
      }
    }
    EXPECT_EQ(d.transition, !held) << f;
  }
}

TEST(SimRendererTest, EveryPresetAndActorRenders) {
  for (const std::string preset : {"pool", "reef", "murky"}) {
    Scenario s = SwimmerScenario(preset, 21);
    RobotSpec* robot = s.add_robot();
    robot->mutable_start()->set_x(-0.8f);
    robot->mutable_start()->set_y(3.5f);
    robot->mutable_start()->set_z(-1.6f);
    s.set_fish(6);
    FlickerSpec* flicker = s.add_flicker();
    flicker->mutable_position()->set_x(0.9f);
    flicker->mutable_position()->set_y(3.0f);
    flicker->mutable_position()->set_z(-1.7f);
    flicker->set_frequency_hz(4.0f);
    Signer* signer = s.add_signer();
    signer->set_distance_m(4.0f);
    signer->set_lateral_m(-1.5f);
    signer->set_instruction("STOP GO");
    const Simulation sim = MustCreate(s);
    Renderer renderer(sim.intrinsics(), sim.environment());
    FrameTruth truth;
    const cv::Mat image = renderer.Render(sim.At(2), 2, &truth);
    EXPECT_EQ(image.type(), CV_8UC3);
    EXPECT_EQ(image.size(), cv::Size(640, 480));
    ASSERT_EQ(truth.robots.size(), 1u) << preset;
    EXPECT_GT(truth.robots[0].box.area(), 0) << preset;
    ASSERT_EQ(truth.flickers.size(), 1u) << preset;
    EXPECT_GT(truth.flickers[0].visible_pixels, 0) << preset;
    EXPECT_FALSE(truth.fish.empty()) << preset;
    EXPECT_EQ(truth.divers.size(), 2u) << preset;
  }
}

TEST(SimRendererTest, PresetsLookLikeTheirWater) {
  // Mean colour of open-water scenes (BGR): pool cyan, reef blue with red
  // gone, murky green.
  auto mean_of = [](const std::string& preset) {
    Scenario s = SwimmerScenario(preset, 8);
    s.clear_swimmer();
    const Simulation sim = MustCreate(s);
    Renderer renderer(sim.intrinsics(), sim.environment());
    return cv::mean(renderer.Render(sim.At(0), 0, nullptr));
  };
  const cv::Scalar pool = mean_of("pool"), reef = mean_of("reef"),
                   murky = mean_of("murky");
  EXPECT_GT(pool[0], pool[2] * 1.5);  // Blue over red.
  EXPECT_GT(pool[1], pool[2] * 1.3);  // Green over red: cyan.
  EXPECT_GT(reef[0], reef[1]);        // Blue over green.
  EXPECT_LT(reef[2], 25);             // Red absorbed.
  EXPECT_GT(murky[1], murky[0]);      // Green over blue.
}

TEST(SimScenarioTest, InstructionWordsMustBeGrammarTokens) {
  auto tokens = InstructionTokens("CONTD PARAM 3 DECREASE GO");
  ASSERT_TRUE(tokens.ok()) << tokens.status();
  ASSERT_EQ(tokens->size(), 4u);
  EXPECT_EQ((*tokens)[1].first, "PARAM 3");
  EXPECT_EQ((*tokens)[1].second.left, fsm::Gesture::kThree);
  auto bad = InstructionTokens("STOP HOVR GO");
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(bad.status().message()), HasSubstr("HOVR"));

  Scenario s;
  s.add_signer()->set_instruction("STOP JUMP GO");
  EXPECT_EQ(Simulation::Create(s).status().code(),
            absl::StatusCode::kInvalidArgument);
  Scenario p;
  p.set_preset("lake");
  EXPECT_THAT(std::string(Simulation::Create(p).status().message()),
              HasSubstr("lake"));
}

TEST(SimScenarioTest, ShippedScenariosLoadAndBadFilesNameTheirLine) {
  for (const auto& entry : std::filesystem::directory_iterator(
           std::string(DIVERLINK_SOURCE_DIR) + "/config/scenarios")) {
    auto s = Simulation::LoadScenario(entry.path().string());
    ASSERT_TRUE(s.ok()) << s.status();
    EXPECT_TRUE(Simulation::Create(*s).ok()) << entry.path();
  }
  const std::string path = testing::MakeTempDir() + "/bad-scenario.textproto";
  std::ofstream(path) << "preset: \"pool\"\nswimer { }\n";
  auto bad = Simulation::LoadScenario(path);
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(bad.status().message()), HasSubstr(path + ":2:"));
}

TEST(SimDatasetTest, SplitsUseDisjointSeedsAndTheTestRangeIsReserved) {
  const SeedRange train = SeedsOf(Split::kTrain), val = SeedsOf(Split::kVal),
                  test = SeedsOf(Split::kTest);
  auto disjoint = [](SeedRange a, SeedRange b) {
    return a.first + a.count <= b.first || b.first + b.count <= a.first;
  };
  EXPECT_TRUE(disjoint(train, val));
  EXPECT_TRUE(disjoint(train, test));
  EXPECT_TRUE(disjoint(val, test));
  EXPECT_EQ(test.first, 9'000'000u);

  auto a = EpisodeScenario(EpisodeKind::kSwimmer, Split::kVal, 3, 30, 320, 240);
  auto b = EpisodeScenario(EpisodeKind::kSwimmer, Split::kVal, 3, 30, 320, 240);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->SerializeAsString(), b->SerializeAsString());
  EXPECT_EQ(a->seed(), val.first + 3);
  EXPECT_EQ(EpisodeScenario(EpisodeKind::kSigner, Split::kVal, val.count, 30,
                            320, 240)
                .status()
                .code(),
            absl::StatusCode::kInvalidArgument);
  for (EpisodeKind kind : {EpisodeKind::kSwimmer, EpisodeKind::kSigner}) {
    for (uint64_t i = 0; i < 8; ++i) {
      auto s = EpisodeScenario(kind, Split::kTrain, i, 20, 320, 240);
      ASSERT_TRUE(s.ok());
      EXPECT_TRUE(Simulation::Create(*s).ok()) << s->name();
    }
  }
}

// Signers' episodes must be able to show every gesture (a model never shown
// a held "four" cannot read NUM 4), in instructions the decoder takes.
TEST(SimDatasetTest, RandomInstructionsAreWellFormedAndShowEveryGesture) {
  auto grammar = fsm::LoadBuiltinGrammar("default");
  ASSERT_TRUE(grammar.ok()) << grammar.status();
  fsm::DecoderOptions token_per_frame;
  token_per_frame.hold_frames = 1;
  std::set<fsm::Gesture> shown;
  for (uint64_t seed = 0; seed < 300; ++seed) {
    const std::string instruction = RandomInstruction(seed);
    EXPECT_EQ(instruction, RandomInstruction(seed));
    auto tokens = InstructionTokens(instruction);
    ASSERT_TRUE(tokens.ok()) << tokens.status();
    fsm::Decoder decoder(*grammar, token_per_frame);
    absl::Time t = absl::UnixEpoch();
    int emitted = 0;
    for (const auto& [name, pair] : *tokens) {
      shown.insert(pair.left);
      shown.insert(pair.right);
      emitted += decoder.Observe(pair, t).emitted != nullptr;
      decoder.Observe(std::nullopt, t + absl::Milliseconds(50));
      t += absl::Milliseconds(100);
    }
    EXPECT_EQ(emitted, 1) << instruction;
  }
  EXPECT_EQ(shown.size(), static_cast<size_t>(fsm::kGestureCount));
}

TEST(SimCliTest, RenderWritesFramesAndOneTruthLineEach) {
  const std::string out = testing::MakeTempDir() + "/frames";
  const std::string command =
      std::string(DIVERLINK_BINARY_DIR) +
      "/sim/diverlink-synth render --scenario=" + DIVERLINK_SOURCE_DIR +
      "/config/scenarios/signer-stop-hover.textproto --frames=12 --out=" + out +
      " > /dev/null";
  ASSERT_EQ(std::system(command.c_str()), 0);
  std::ifstream truth(out + "/truth.jsonl");
  std::string line;
  int lines = 0;
  while (std::getline(truth, line)) {
    EXPECT_THAT(line, HasSubstr(absl::StrCat("\"frame\":", lines, ",")));
    ++lines;
  }
  EXPECT_EQ(lines, 12);
  const cv::Mat first = cv::imread(out + "/000000.jpg");
  EXPECT_EQ(first.size(), cv::Size(640, 480));
  EXPECT_TRUE(std::filesystem::exists(out + "/scenario.textproto"));

  const std::string bad =
      std::string(DIVERLINK_BINARY_DIR) +
      "/sim/diverlink-synth render --scenario=/nonexistent --out=" + out +
      " 2> /dev/null";
  EXPECT_NE(std::system(bad.c_str()), 0);
}

}  // namespace
}  // namespace diverlink::sim
