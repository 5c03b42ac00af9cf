// SPDX-License-Identifier: Apache-2.0

#include "eval/gesture_eval.h"

#include <algorithm>
#include <array>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <sstream>
#include <utility>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "absl/time/clock.h"
#include "fsm/builtin_grammars.h"
#include "fsm/decoder.h"
#include "opencv2/imgcodecs.hpp"
#include "perception/region_gesture_recognizer.h"
#include "sim/renderer.h"
#include "sim/simulation.h"

namespace diverlink::eval {
namespace {

using fsm::Gesture;
using fsm::kGestureCount;

constexpr int kJpegQuality = 95;  // As diverlink-synth writes data sets.
// Hands with fewer visible pixels are not counted (a few fingertips behind
// the other hand carry no gesture).
constexpr int kMinVisiblePixels = 50;
// Frames each token is held in the instruction videos (the decoder needs
// hold_frames of them).
constexpr int kVideoHoldMargin = 4;

// Per-hand counts: rows are the labelled class, columns the recognised one
// and a last column for "no hand of that side".
struct Confusion {
  std::array<std::array<int64_t, kGestureCount + 1>, kGestureCount> counts{};

  void Add(Gesture truth, std::optional<Gesture> found) {
    ++counts[static_cast<int>(truth)]
            [found ? static_cast<int>(*found) : kGestureCount];
  }
  int64_t Row(int g) const {
    int64_t n = 0;
    for (int64_t c : counts[g]) n += c;
    return n;
  }
  int64_t Correct() const {
    int64_t n = 0;
    for (int g = 0; g < kGestureCount; ++g) n += counts[g][g];
    return n;
  }
  int64_t Total() const {
    int64_t n = 0;
    for (int g = 0; g < kGestureCount; ++g) n += Row(g);
    return n;
  }
};

double Pct(int64_t n, int64_t d) { return d > 0 ? 100.0 * n / d : 0.0; }

float Iou(const cv::Rect2f& a, const cv::Rect2f& b) {
  const float inter = (a & b).area();
  const float all = a.area() + b.area() - inter;
  return all > 0 ? inter / all : 0.0f;
}

// Whether the region pipeline's selector proposed a region on `hand` (IoU
// >= 0.5): where pipeline A loses a hand before the CNN sees it.
bool RegionOnHand(const perception::RegionGestureRecognizer& recognizer,
                  const cv::Rect& hand) {
  for (const perception::HandRegion& r : recognizer.last_regions()) {
    if (Iou(r.box, cv::Rect2f(hand)) >= 0.5f) return true;
  }
  return false;
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

absl::Duration FrameInterval(const sim::Scenario& scenario) {
  return absl::Seconds(1.0 / std::max(1.0f, scenario.fps()));
}

// Runs the recognizer on a JPEG frame, timing decode + recognition.
absl::StatusOr<std::vector<perception::HandDetection>> Recognize(
    perception::GestureRecognizer& recognizer, const std::vector<uchar>& jpeg,
    absl::Time time, std::vector<double>& ms) {
  const absl::Time start = absl::Now();
  const cv::Mat image = cv::imdecode(jpeg, cv::IMREAD_COLOR);
  if (image.empty()) return absl::DataLossError("cannot decode a frame");
  auto hands = recognizer.Recognize(image, time);
  ms.push_back(absl::ToDoubleMilliseconds(absl::Now() - start));
  return hands;
}

std::optional<Gesture> HandOnSide(
    const std::vector<perception::HandDetection>& hands,
    perception::HandSide side) {
  for (const perception::HandDetection& h : hands) {
    if (h.side == side) return h.gesture;
  }
  return std::nullopt;
}

void PrintConfusion(const Confusion& c, std::FILE* out) {
  std::string header = "| label \\ found |", rule = "|---|";
  for (int g = 0; g < kGestureCount; ++g) {
    absl::StrAppend(&header, " ", fsm::GestureName(static_cast<Gesture>(g)),
                    " |");
    absl::StrAppend(&rule, "---|");
  }
  std::fprintf(out, "%s none | accuracy |\n%s---|---|\n", header.c_str(),
               rule.c_str());
  for (int g = 0; g < kGestureCount; ++g) {
    std::string line =
        absl::StrCat("| ", fsm::GestureName(static_cast<Gesture>(g)), " |");
    for (int64_t n : c.counts[g]) absl::StrAppend(&line, " ", n, " |");
    absl::StrAppendFormat(&line, " %.1f %% of %d |",
                          Pct(c.counts[g][g], c.Row(g)), c.Row(g));
    std::fprintf(out, "%s\n", line.c_str());
  }
  std::fprintf(out, "\nGesture accuracy: %lld / %lld hands (%.2f %%).\n",
               static_cast<long long>(c.Correct()),
               static_cast<long long>(c.Total()), Pct(c.Correct(), c.Total()));
}

// Emitted instruction texts when `decoder` sees `tokens`, one per frame.
std::vector<std::string> Decode(
    fsm::Decoder& decoder,
    const std::vector<std::optional<fsm::GesturePair>>& tokens,
    absl::Duration frame_interval) {
  std::vector<std::string> emitted;
  absl::Time t = absl::UnixEpoch();
  for (const auto& token : tokens) {
    const fsm::Step step = decoder.Observe(token, t);
    if (step.emitted != nullptr) emitted.push_back(step.emitted->Text());
    t += frame_interval;
  }
  return emitted;
}

// A frame of a video as the recognizer saw it.
struct SeenFrame {
  int index;
  const sim::FrameTruth& truth;
  const std::vector<perception::HandDetection>& hands;
  const perception::GestureRecognizer& recognizer;
};

// Renders every frame of `scenario`, sends it as JPEG through a fresh
// recognizer (frame times from the scenario's rate) and shows each result
// to `visit`.
absl::Status ForEachFrame(const sim::Scenario& scenario,
                          const RecognizerFactory& make,
                          std::vector<double>& ms,
                          const std::function<void(const SeenFrame&)>& visit) {
  auto simulation = sim::Simulation::Create(scenario);
  if (!simulation.ok()) return simulation.status();
  auto recognizer = make();
  if (!recognizer.ok()) return recognizer.status();
  sim::Renderer renderer(simulation->intrinsics(), simulation->environment());
  const std::vector<int> jpeg_params = {cv::IMWRITE_JPEG_QUALITY, kJpegQuality};
  std::vector<uchar> jpeg;
  for (int f = 0; f < simulation->frames(); ++f) {
    sim::FrameTruth truth;
    const cv::Mat image = renderer.Render(simulation->At(f), f, &truth);
    cv::imencode(".jpg", image, jpeg, jpeg_params);
    auto hands = Recognize(**recognizer, jpeg,
                           absl::UnixEpoch() + f * FrameInterval(scenario), ms);
    if (!hands.ok()) return hands.status();
    visit({f, truth, *hands, **recognizer});
  }
  return absl::OkStatus();
}

absl::StatusOr<std::shared_ptr<const fsm::Grammar>> DefaultGrammar() {
  return fsm::LoadBuiltinGrammar("default");
}

// How one set of instruction videos decoded.
struct VideoSetResult {
  int correct = 0;         // Videos that emitted exactly their instruction.
  int gestures = 0;        // Tokens signed.
  int gestures_right = 0;  // Tokens seen in some frame of their hold.
  std::vector<std::string> failures;  // "expected" -> emitted, per miss.
};

// Signs every EvalInstructions() once, video i with the signer of episode
// first_episode + i, through a fresh recognizer and decoder each.
absl::StatusOr<VideoSetResult> RunVideoSet(
    const GestureEvalOptions& options, uint64_t first_episode,
    const std::shared_ptr<const fsm::Grammar>& grammar,
    const RecognizerFactory& make, std::vector<double>& ms) {
  VideoSetResult result;
  for (size_t i = 0; i < EvalInstructions().size(); ++i) {
    const std::string& instruction = EvalInstructions()[i];
    auto words = sim::InstructionTokens(instruction);
    if (!words.ok()) return words.status();
    auto scenario =
        sim::EpisodeScenario(sim::EpisodeKind::kSigner, options.split,
                             first_episode + i, 1, 640, 480);
    if (!scenario.ok()) return scenario.status();
    sim::Signer& signer = *scenario->mutable_signer(0);
    signer.set_instruction(instruction);
    signer.set_hold_frames(options.hold_frames + kVideoHoldMargin);
    const int per_token = signer.hold_frames() + signer.transition_frames();
    scenario->set_frames(signer.lead_in_frames() +
                         static_cast<int>(words->size()) * per_token + 10);
    std::vector<std::optional<fsm::GesturePair>> seen, labelled;
    absl::Status s = ForEachFrame(*scenario, make, ms, [&](const SeenFrame& f) {
      seen.push_back(perception::TokenOf(f.hands));
      const auto& divers = f.truth.divers;
      std::optional<fsm::GesturePair> label;
      if (!divers.empty() && divers[0].left_gesture &&
          divers[0].right_gesture && !divers[0].transition) {
        label =
            fsm::GesturePair{*divers[0].left_gesture, *divers[0].right_gesture};
      }
      labelled.push_back(label);
    });
    if (!s.ok()) return s;
    const absl::Duration interval = FrameInterval(*scenario);
    fsm::DecoderOptions decoder_options;
    decoder_options.hold_frames = options.hold_frames;
    fsm::Decoder oracle(grammar, decoder_options);
    const std::vector<std::string> expected =
        Decode(oracle, labelled, interval);
    if (expected.size() != 1) {
      return absl::InternalError(absl::StrCat(
          "gestures: the labelled tokens of \"", instruction, "\" decode to ",
          expected.size(), " instructions; the video or list is wrong"));
    }
    fsm::Decoder decoder(grammar, decoder_options);
    const std::vector<std::string> emitted = Decode(decoder, seen, interval);
    // A gesture (token) counts as recognised when some frame of its hold
    // saw it.
    auto simulation = sim::Simulation::Create(*scenario);
    if (!simulation.ok()) return simulation.status();
    for (const sim::ScriptedToken& t : simulation->scripts()[0]) {
      ++result.gestures;
      for (int f = t.first_frame;
           f <= t.last_frame && f < static_cast<int>(seen.size()); ++f) {
        if (seen[f] && seen[f]->left == t.pair.left &&
            seen[f]->right == t.pair.right) {
          ++result.gestures_right;
          break;
        }
      }
    }
    if (emitted == expected) {
      ++result.correct;
    } else {
      result.failures.push_back(absl::StrCat(
          "  \"", expected[0], "\" -> ",
          emitted.empty() ? "nothing" : absl::StrJoin(emitted, " | ")));
    }
  }
  return result;
}

}  // namespace

const std::vector<std::string>& EvalInstructions() {
  static const auto* instructions = new std::vector<std::string>{
      // gestures.md's six, in its order.
      "STOP HOVER 5 GO", "CONTD SNAP 2 GO", "CONTD PARAM 3 DECREASE GO",
      "STOP EXEC 1 GO", "STOP EXEC 2 AND SNAP GO", "STOP SNAP 5 AND FOLLOW GO",
      // Every task, with and without durations, and the other arguments.
      "STOP FOLLOW GO", "STOP LEFT 2 GO", "STOP RIGHT 3 GO", "STOP UP 1 GO",
      "STOP DOWN 4 GO", "STOP HOVER GO", "STOP EXEC 4 GO",
      "STOP EXEC 0 AND HOVER 2 GO", "CONTD PARAM 0 INCREASE GO",
      "CONTD PARAM 1 DEFAULT GO", "CONTD PARAM 5 INCREASE AND SNAP 1 GO",
      "CONTD PARAM 2 DECREASE AND PARAM 4 INCREASE GO",
      "STOP LEFT 1 AND RIGHT 1 GO", "STOP UP 2 AND DOWN 2 GO",
      "STOP FOLLOW 3 AND HOVER 1 GO", "STOP SNAP GO", "CONTD SNAP GO",
      "STOP DOWN AND SNAP 3 GO", "STOP RIGHT 5 AND EXEC 3 GO",
      "CONTD PARAM 4 DEFAULT AND FOLLOW GO", "STOP HOVER 3 AND FOLLOW GO",
      "STOP EXEC 5 GO", "CONTD PARAM 3 INCREASE GO", "STOP LEFT AND UP 1 GO",
      "STOP FOLLOW 1 AND SNAP 2 AND LEFT GO",
      "CONTD PARAM 1 DECREASE AND SNAP 4 GO"};
  return *instructions;
}

absl::Status RunGestureEval(const GestureEvalOptions& options,
                            const RecognizerFactory& make, std::FILE* out) {
  if (options.split == sim::Split::kTrain) {
    return absl::InvalidArgumentError(
        "gestures: evaluate on val or test, not on the training split");
  }
  if (options.episodes <= 0 || options.frames <= 0 ||
      options.hold_frames <= 0) {
    return absl::InvalidArgumentError(
        "gestures: --episodes, --frames and --hold_frames must be positive");
  }
  if (options.video_sets < 1 || options.video_sets > kMaxVideoSets) {
    return absl::InvalidArgumentError(
        absl::StrCat("gestures: --video_sets must be 1-", kMaxVideoSets,
                     ", not ", options.video_sets));
  }
  auto grammar = DefaultGrammar();
  if (!grammar.ok()) return grammar.status();
  std::vector<double> ms;

  // Per-hand accuracy on the data set's signer episodes.
  Confusion confusion;
  std::map<std::string, Confusion> by_preset;
  int64_t token_frames = 0, tokens_right = 0, hands_with_region = 0;
  bool region_pipeline = false;
  for (int e = 0; e < options.episodes; ++e) {
    auto scenario = sim::EpisodeScenario(
        sim::EpisodeKind::kSigner, options.split, e, options.frames, 640, 480);
    if (!scenario.ok()) return scenario.status();
    const std::string preset = scenario->preset();
    absl::Status s = ForEachFrame(*scenario, make, ms, [&](const SeenFrame& f) {
      const sim::FrameTruth& truth = f.truth;
      const bool held = !truth.divers.empty() &&
                        truth.divers[0].left_gesture.has_value() &&
                        !truth.divers[0].transition;
      if (!held) return;
      bool both_right = true;
      int counted = 0;
      for (const sim::HandTruth& h : truth.hands) {
        if (h.visible_pixels < kMinVisiblePixels) continue;
        const auto found =
            HandOnSide(f.hands, h.right_hand ? perception::HandSide::kRight
                                             : perception::HandSide::kLeft);
        confusion.Add(h.gesture, found);
        const auto* region =
            dynamic_cast<const perception::RegionGestureRecognizer*>(
                &f.recognizer);
        region_pipeline = region != nullptr;
        hands_with_region += region != nullptr && RegionOnHand(*region, h.box);
        by_preset[preset].Add(h.gesture, found);
        both_right = both_right && found == h.gesture;
        ++counted;
      }
      if (counted == 2) {
        ++token_frames;
        tokens_right += both_right;
      }
    });
    if (!s.ok()) return s;
  }
  const sim::SeedRange seeds = sim::SeedsOf(options.split);
  std::fprintf(out,
               "Per-hand gesture accuracy on the sim's %s split: %d signer "
               "episodes (seeds %llu + 0..%d), %d frames each, 640x480, JPEG "
               "quality %d; frames where a token is held, hands with >= %d "
               "visible pixels. A hand is right when the hand found on its "
               "side has its class.\n\n",
               options.split == sim::Split::kVal ? "val" : "test",
               options.episodes, static_cast<unsigned long long>(seeds.first),
               options.episodes - 1, options.frames, kJpegQuality,
               kMinVisiblePixels);
  PrintConfusion(confusion, out);
  for (const auto& [preset, c] : by_preset) {
    std::fprintf(out, "  %s: %lld / %lld (%.2f %%)\n", preset.c_str(),
                 static_cast<long long>(c.Correct()),
                 static_cast<long long>(c.Total()),
                 Pct(c.Correct(), c.Total()));
  }
  std::fprintf(out,
               "Whole tokens (both hands right): %lld / %lld frames "
               "(%.2f %%).\n",
               static_cast<long long>(tokens_right),
               static_cast<long long>(token_frames),
               Pct(tokens_right, token_frames));
  if (region_pipeline) {
    std::fprintf(out,
                 "Hands with a selected region on them (IoU >= 0.5): %lld / "
                 "%lld (%.2f %%).\n",
                 static_cast<long long>(hands_with_region),
                 static_cast<long long>(confusion.Total()),
                 Pct(hands_with_region, confusion.Total()));
  }
  std::fprintf(out, "\n");

  // Instruction videos.
  int correct = 0, videos = 0;
  for (int set = 0; set < options.video_sets; ++set) {
    const uint64_t first_episode =
        kInstructionFirstEpisode + set * kInstructionSetStride;
    auto result = RunVideoSet(options, first_episode, *grammar, make, ms);
    if (!result.ok()) return result.status();
    std::fprintf(
        out,
        "Instruction videos (%zu, seeds %llu + %llu.., each token "
        "held %d + %d frames, decoder hold %d): %d / %zu "
        "instructions (%d / %d gestures seen in their hold).\n",
        EvalInstructions().size(), static_cast<unsigned long long>(seeds.first),
        static_cast<unsigned long long>(first_episode), options.hold_frames,
        kVideoHoldMargin, options.hold_frames, result->correct,
        EvalInstructions().size(), result->gestures_right, result->gestures);
    for (const std::string& f : result->failures) {
      std::fprintf(out, "%s\n", f.c_str());
    }
    correct += result->correct;
    videos += static_cast<int>(EvalInstructions().size());
  }
  if (options.video_sets > 1) {
    std::fprintf(out, "All %d sets: %d / %d instruction videos (%.1f %%).\n",
                 options.video_sets, correct, videos, Pct(correct, videos));
  }
  const double median = Median(ms);
  std::fprintf(out,
               "\nPaper (real footage): small CNN 24/30 (78 %%) at 17-18 FPS, "
               "SSD 27/30 (88.8 %%), Faster R-CNN 29/30 (93.8 %%).\n"
               "Decode + recognise: median %.2f ms (%.0f frames/s) over %zu "
               "640x480 JPEG frames, beside the evaluation's own work "
               "(bench/gesture_bench gives the speed figures).\n",
               median, median > 0 ? 1000 / median : 0.0, ms.size());
  return absl::OkStatus();
}

absl::Status RunRealGestureEval(const std::string& real_dir,
                                const RecognizerFactory& make, std::FILE* out) {
  auto grammar = DefaultGrammar();
  if (!grammar.ok()) return grammar.status();
  std::error_code ec;
  auto read = [](const std::filesystem::path& path) {
    std::ifstream in(path, std::ios::binary);
    return std::vector<uchar>(std::istreambuf_iterator<char>(in), {});
  };
  std::vector<double> ms;
  // hover/: frames by number through the decoder at hold 2.
  const std::filesystem::path hover = std::filesystem::path(real_dir) / "hover";
  if (!std::filesystem::is_directory(hover, ec)) {
    std::fprintf(out, "hover: skipped (no %s)\n", hover.c_str());
  } else {
    std::vector<std::pair<int, std::filesystem::path>> frames;
    for (const auto& entry : std::filesystem::directory_iterator(hover, ec)) {
      int number = 0;
      if (entry.path().extension() == ".jpg" &&
          absl::SimpleAtoi(entry.path().stem().string(), &number)) {
        frames.emplace_back(number, entry.path());
      }
    }
    std::sort(frames.begin(), frames.end());
    auto recognizer = make();
    if (!recognizer.ok()) return recognizer.status();
    fsm::DecoderOptions decoder_options;
    decoder_options.hold_frames = 2;  // The authors' setting for this footage.
    fsm::Decoder decoder(*grammar, decoder_options);
    std::vector<std::string> emitted, per_frame;
    absl::Time t = absl::UnixEpoch();
    for (const auto& [number, path] : frames) {
      auto hands = Recognize(**recognizer, read(path), t, ms);
      if (!hands.ok()) {
        return absl::DataLossError(
            absl::StrCat(path.string(), ": ", hands.status().message()));
      }
      const auto token = perception::TokenOf(*hands);
      per_frame.push_back(
          token ? absl::StrCat(number, ":{", fsm::GestureName(token->left), ",",
                               fsm::GestureName(token->right), "}")
                : absl::StrCat(number, ":-"));
      const fsm::Step step = decoder.Observe(token, t);
      if (step.emitted != nullptr) emitted.push_back(step.emitted->Text());
      t += absl::Milliseconds(100);
    }
    const bool ok = emitted.size() == 1 && emitted[0] == "STOP HOVER GO";
    std::fprintf(out,
                 "hover (%zu real frames, decoder hold 2): emitted [%s]; "
                 "expected [STOP HOVER GO]: %s\n  tokens per frame: %s\n",
                 frames.size(), absl::StrJoin(emitted, " | ").c_str(),
                 ok ? "correct" : "WRONG",
                 absl::StrJoin(per_frame, " ").c_str());
  }
  // stills/: per hand against labels.csv (image,image_left,image_right,...).
  const std::filesystem::path stills =
      std::filesystem::path(real_dir) / "stills";
  std::ifstream labels(stills / "labels.csv");
  if (!labels) {
    std::fprintf(out, "stills: skipped (no %s)\n",
                 (stills / "labels.csv").c_str());
    return absl::OkStatus();
  }
  int hands_total = 0, hands_right = 0;
  std::string line, details;
  bool header = true;
  while (std::getline(labels, line)) {
    if (line.empty() || line[0] == '#') continue;
    if (header) {  // image,image_left,image_right,token_left,token_right,sure
      header = false;
      continue;
    }
    const std::vector<std::string> cells = absl::StrSplit(line, ',');
    if (cells.size() < 5) {
      return absl::InvalidArgumentError(absl::StrCat(
          (stills / "labels.csv").string(), ": bad line \"", line, "\""));
    }
    auto recognizer = make();
    if (!recognizer.ok()) return recognizer.status();
    auto hands =
        Recognize(**recognizer, read(stills / cells[0]), absl::UnixEpoch(), ms);
    if (!hands.ok()) {
      return absl::DataLossError(
          absl::StrCat(cells[0], ": ", hands.status().message()));
    }
    // The diver's left hand is labelled token_left.
    const std::array<std::pair<perception::HandSide, std::string>, 2> sides = {
        std::make_pair(perception::HandSide::kLeft, cells[3]),
        std::make_pair(perception::HandSide::kRight, cells[4])};
    std::string found_text;
    for (const auto& [side, label] : sides) {
      const auto found = HandOnSide(*hands, side);
      ++hands_total;
      const bool right = found && label == fsm::GestureName(*found);
      hands_right += right;
      absl::StrAppend(&found_text, found_text.empty() ? "" : ",",
                      found ? fsm::GestureName(*found) : "-");
    }
    absl::StrAppend(&details, "  ", cells[0], ": label {", cells[3], ",",
                    cells[4], "} found {", found_text, "}\n");
  }
  std::fprintf(out, "stills: %d / %d hands right (class and side)\n%s",
               hands_right, hands_total, details.c_str());
  return absl::OkStatus();
}

}  // namespace diverlink::eval
