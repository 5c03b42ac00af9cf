// SPDX-License-Identifier: Apache-2.0

#include "eval/marker_eval.h"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <memory>
#include <optional>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/time/clock.h"
#include "opencv2/imgcodecs.hpp"
#include "perception/markers.h"
#include "sim/renderer.h"
#include "sim/simulation.h"

namespace diverlink::eval {
namespace {

constexpr int kJpegQuality = 95;  // As gesture_eval and diverlink-synth.
// Episodes start here in the split, away from `gestures`' signer episodes
// and instruction videos (same split, different scenes).
constexpr uint64_t kMarkerFirstEpisode = 70'000;

std::string Rate(int64_t n, int64_t d) {
  if (d == 0) return "—";
  return absl::StrFormat("%.1f %% (%lld/%lld)", 100.0 * n / d,
                         static_cast<long long>(n), static_cast<long long>(d));
}

// The frame after a JPEG round trip.
absl::StatusOr<cv::Mat> ThroughJpeg(const cv::Mat& image) {
  std::vector<uchar> jpeg;
  cv::imencode(".jpg", image, jpeg, {cv::IMWRITE_JPEG_QUALITY, kJpegQuality});
  cv::Mat out = cv::imdecode(jpeg, cv::IMREAD_COLOR);
  if (out.empty()) return absl::DataLossError("cannot decode a frame");
  return out;
}

// A render of one scene: its simulation and renderer.
struct Scene {
  sim::Simulation simulation;
  std::unique_ptr<sim::Renderer> renderer;
};

absl::StatusOr<Scene> MakeScene(const sim::Scenario& scenario) {
  auto simulation = sim::Simulation::Create(scenario);
  if (!simulation.ok()) return simulation.status();
  auto renderer = std::make_unique<sim::Renderer>(simulation->intrinsics(),
                                                  simulation->environment());
  return Scene{*std::move(simulation), std::move(renderer)};
}

bool SameToken(const std::optional<fsm::GesturePair>& a,
               const fsm::GesturePair& b) {
  return a && a->left == b.left && a->right == b.right;
}

// One episode: the signer with pair cards and the same signer signing with
// its hands, frame by frame, into `cell`.
absl::Status RunEpisode(
    const sim::Scenario& hands_scenario,
    const std::shared_ptr<const perception::MarkerCardDeck>& deck,
    const RecognizerFactory& region, const RecognizerFactory& detector,
    MarkerCell& cell) {
  sim::Scenario cards_scenario = hands_scenario;
  cards_scenario.mutable_signer(0)->set_cards("pair");
  auto cards = MakeScene(cards_scenario);
  if (!cards.ok()) return cards.status();
  auto hands = MakeScene(hands_scenario);
  if (!hands.ok()) return hands.status();
  perception::MarkerGestureRecognizer markers(deck, std::nullopt);
  auto by_region = region();
  if (!by_region.ok()) return by_region.status();
  auto by_detector = detector();
  if (!by_detector.ok()) return by_detector.status();
  const absl::Duration interval =
      absl::Seconds(1.0 / std::max(1.0, cards->simulation.fps()));
  for (int f = 0; f < cards->simulation.frames(); ++f) {
    const absl::Time time = absl::UnixEpoch() + f * interval;
    sim::FrameTruth card_truth, hand_truth;
    auto card_image = ThroughJpeg(
        cards->renderer->Render(cards->simulation.At(f), f, &card_truth));
    if (!card_image.ok()) return card_image.status();
    auto hand_image = ThroughJpeg(
        hands->renderer->Render(hands->simulation.At(f), f, &hand_truth));
    if (!hand_image.ok()) return hand_image.status();
    auto read_cards = markers.Recognize(*card_image, time);
    if (!read_cards.ok()) return read_cards.status();
    auto read_region = (*by_region)->Recognize(*hand_image, time);
    if (!read_region.ok()) return read_region.status();
    auto read_detector = (*by_detector)->Recognize(*hand_image, time);
    if (!read_detector.ok()) return read_detector.status();
    const auto marker_token = perception::TokenOf(*read_cards);
    const auto region_token = perception::TokenOf(*read_region);
    const auto detector_token = perception::TokenOf(*read_detector);

    // Both renders script the same tokens from the same seed.
    if (card_truth.divers.empty()) continue;
    const sim::DiverTruth& diver = card_truth.divers[0];
    for (const sim::CardTruth& c : card_truth.cards) {
      if (!c.visible) continue;
      ++cell.card_frames;
      cell.cards_detected += std::any_of(
          markers.last_markers().begin(), markers.last_markers().end(),
          [&c](const perception::DetectedMarker& m) {
            return m.id == c.marker_id;
          });
    }
    if (diver.transition) {
      ++cell.transition_frames;
      cell.marker_false += marker_token.has_value();
      cell.region_false += region_token.has_value();
      cell.detector_false += detector_token.has_value();
    } else if (diver.left_gesture && diver.right_gesture) {
      const fsm::GesturePair held{*diver.left_gesture, *diver.right_gesture};
      ++cell.token_frames;
      cell.marker_tokens += SameToken(marker_token, held);
      cell.region_tokens += SameToken(region_token, held);
      cell.detector_tokens += SameToken(detector_token, held);
    }
  }
  return absl::OkStatus();
}

absl::Status WriteCsv(const std::string& dir,
                      const std::vector<MarkerCell>& cells) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  const std::string path = (std::filesystem::path(dir) / "markers.csv");
  std::ofstream out(path);
  out << "preset,distance_m,card_frames,cards_detected,token_frames,"
         "marker_tokens,region_tokens,detector_tokens,transition_frames,"
         "marker_false,region_false,detector_false\n";
  for (const MarkerCell& c : cells) {
    out << c.preset << "," << c.distance_m << "," << c.card_frames << ","
        << c.cards_detected << "," << c.token_frames << "," << c.marker_tokens
        << "," << c.region_tokens << "," << c.detector_tokens << ","
        << c.transition_frames << "," << c.marker_false << "," << c.region_false
        << "," << c.detector_false << "\n";
  }
  out.close();
  if (!out) return absl::UnavailableError(absl::StrCat("cannot write ", path));
  return absl::OkStatus();
}

}  // namespace

absl::Status RunMarkerEval(const MarkerEvalOptions& options,
                           const RecognizerFactory& region,
                           const RecognizerFactory& detector, std::FILE* out,
                           std::vector<MarkerCell>* cells) {
  if (options.split == sim::Split::kTrain) {
    return absl::InvalidArgumentError(
        "markers: evaluate on val or test, not on the training split");
  }
  if (options.episodes <= 0 || options.frames <= 0) {
    return absl::InvalidArgumentError(
        "markers: --episodes_per_cell and --frames must be positive");
  }
  auto deck = perception::MarkerCardDeck::Builtin();
  if (!deck.ok()) return deck.status();
  const absl::Time start = absl::Now();
  std::vector<MarkerCell> results;
  for (const std::string& preset : options.presets) {
    for (float distance : options.distances_m) {
      MarkerCell cell;
      cell.preset = preset;
      cell.distance_m = distance;
      // The same episodes in every cell, so that cells differ only in the
      // water and the distance (not in the lens, the instruction or the
      // signer).
      for (int e = 0; e < options.episodes; ++e) {
        auto scenario =
            sim::EpisodeScenario(sim::EpisodeKind::kSigner, options.split,
                                 kMarkerFirstEpisode + static_cast<uint64_t>(e),
                                 options.frames, 640, 480);
        if (!scenario.ok()) return scenario.status();
        // The episode's camera, signer, instruction and timing; this cell's
        // water and distance.
        scenario->set_preset(preset);
        scenario->mutable_signer(0)->set_distance_m(distance);
        if (absl::Status s =
                RunEpisode(*scenario, *deck, region, detector, cell);
            !s.ok()) {
          return absl::Status(
              s.code(),
              absl::StrCat("markers: ", scenario->name(), " (", preset, ", ",
                           distance, " m): ", s.message()));
        }
      }
      results.push_back(cell);
    }
  }
  const sim::SeedRange seeds = sim::SeedsOf(options.split);
  std::fprintf(
      out,
      "Marker cards vs hand gestures on the sim's %s split: per cell %d "
      "signer episodes (seeds %llu + %llu.., the same in every cell: their "
      "lens, instruction and timing, this cell's water and distance), %d "
      "frames each, 640x480, JPEG quality %d, rendered twice from one seed: "
      "holding the built-in deck's whole-token cards (0.1 m markers on "
      "0.14 m boards) and signing with the hands.\n\n",
      options.split == sim::Split::kVal ? "val" : "test", options.episodes,
      static_cast<unsigned long long>(seeds.first),
      static_cast<unsigned long long>(kMarkerFirstEpisode), options.frames,
      kJpegQuality);
  std::fprintf(out,
               "| water | distance | marker detection | marker token | hands "
               "token (region) | hands token (detector) | false tokens on "
               "transitions: markers / region / detector |\n"
               "|---|---|---|---|---|---|---|\n");
  for (const MarkerCell& c : results) {
    auto pct = [](int64_t n, int64_t d) {
      return d > 0 ? absl::StrFormat("%.1f %%", 100.0 * n / d)
                   : std::string("—");
    };
    std::fprintf(out,
                 "| %s | %g m | %s | %s | %s | %s | %s / %s / %s of %lld |\n",
                 c.preset.c_str(), c.distance_m,
                 Rate(c.cards_detected, c.card_frames).c_str(),
                 Rate(c.marker_tokens, c.token_frames).c_str(),
                 Rate(c.region_tokens, c.token_frames).c_str(),
                 Rate(c.detector_tokens, c.token_frames).c_str(),
                 pct(c.marker_false, c.transition_frames).c_str(),
                 pct(c.region_false, c.transition_frames).c_str(),
                 pct(c.detector_false, c.transition_frames).c_str(),
                 static_cast<long long>(c.transition_frames));
  }
  std::fprintf(out,
               "\nmarker detection: frames whose shown card (visible: in "
               "frame, side >= %.0f px, mostly unoccluded) has its id "
               "detected / such frames (— : no card that large). token: "
               "frames whose recognised token is the held one / frames a "
               "token is held.\n",
               sim::kMinVisibleMarkerSidePx);
  // Timing on stderr: the table stays the same run to run.
  std::fprintf(stderr, "markers: %zu cells in %.0f s\n", results.size(),
               absl::ToDoubleSeconds(absl::Now() - start));
  if (!options.out_dir.empty()) {
    if (absl::Status s = WriteCsv(options.out_dir, results); !s.ok()) return s;
  }
  if (cells) *cells = std::move(results);
  return absl::OkStatus();
}

}  // namespace diverlink::eval
