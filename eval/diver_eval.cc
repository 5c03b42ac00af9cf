// SPDX-License-Identifier: Apache-2.0

#include "eval/diver_eval.h"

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
#include "absl/time/clock.h"
#include "eval/mdpm_eval.h"
#include "eval/mdpm_metrics.h"
#include "opencv2/imgcodecs.hpp"
#include "perception/onnx_detector.h"
#include "sim/renderer.h"
#include "sim/simulation.h"

namespace diverlink::eval {
namespace {

constexpr int kJpegQuality = 95;  // As diverlink-synth writes data sets.
// Diver-free episodes start here in every split, away from the swimmer and
// signer episodes' seeds (the training set's start at 500,000, val's and
// test's at 50,000: all inside their split's range).
constexpr uint64_t kEmptyFirstEpisode = 50'000;

// Where the visibility breakdown splits labelled frames (DiverTruth).
constexpr float kFaintTransmission = 0.2f;
constexpr float kCutInFrame = 0.5f;

constexpr std::array<const char*, 3> kPresets = {"pool", "reef", "murky"};

struct Detector {
  std::unique_ptr<perception::OnnxDetector> onnx;
  std::vector<double> ms;  // Decode + detect, per frame.
};

absl::StatusOr<Detector> MakeDetector(const std::string& model) {
  auto loaded = perception::LoadDetectorModel(model);
  if (!loaded.ok()) return loaded.status();
  auto onnx = perception::OnnxDetector::Create(*loaded);
  if (!onnx.ok()) return onnx.status();
  return Detector{std::move(*onnx), {}};
}

// Decodes `jpeg` and returns the most confident diver box, timing both.
absl::StatusOr<std::optional<cv::Rect>> DetectDiver(
    Detector& detector, const std::vector<uchar>& jpeg) {
  const absl::Time start = absl::Now();
  const cv::Mat image = cv::imdecode(jpeg, cv::IMREAD_COLOR);
  if (image.empty()) return absl::DataLossError("cannot decode a frame");
  auto found = detector.onnx->Detect(image, start);
  if (!found.ok()) return found.status();
  detector.ms.push_back(absl::ToDoubleMilliseconds(absl::Now() - start));
  for (const perception::Detection& d : *found) {
    if (d.object_class == perception::ObjectClass::kDiver)
      return std::optional<cv::Rect>(d.box);
  }
  return std::optional<cv::Rect>();
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

std::string Count(int64_t n, double pct) {
  return absl::StrFormat("%d (%.2f %%)", n, pct);
}

void PrintTable(
    const std::vector<std::pair<std::string, DetectionCounts>>& cols,
    std::FILE* out) {
  std::string header = "| Cases |", rule = "|---|";
  for (const auto& [name, c] : cols) {
    absl::StrAppend(&header, " ", name, " |");
    absl::StrAppend(&rule, "---|");
  }
  std::fprintf(out, "%s\n%s\n", header.c_str(), rule.c_str());
  auto row = [&](const char* label, auto cell) {
    std::string line = absl::StrCat("| ", label, " |");
    for (const auto& [name, c] : cols)
      absl::StrAppend(&line, " ", cell(c), " |");
    std::fprintf(out, "%s\n", line.c_str());
  };
  row("Frames with a diver",
      [](const DetectionCounts& c) { return absl::StrCat(c.labelled()); });
  row("Positive detection", [](const DetectionCounts& c) {
    return Count(c.positive, c.positive_pct());
  });
  row("Missed detection",
      [](const DetectionCounts& c) { return Count(c.missed, c.missed_pct()); });
  row("Wrong detection",
      [](const DetectionCounts& c) { return Count(c.wrong, c.wrong_pct()); });
  row("Mean IoU (positive)", [](const DetectionCounts& c) {
    return absl::StrFormat("%.3f", c.mean_iou_positive());
  });
  row("Mean IoU (all labelled)", [](const DetectionCounts& c) {
    return absl::StrFormat("%.3f", c.mean_iou_all());
  });
  row("Apparent size / label's (positive, geometric mean)",
      [](const DetectionCounts& c) {
        return absl::StrFormat("%.3f", c.size_ratio_positive());
      });
  row("False alarms (diver-free frames)", [](const DetectionCounts& c) {
    return absl::StrFormat("%d / %d (%.2f %%)", c.false_alarms, c.diver_free,
                           c.false_alarm_pct());
  });
}

// `frames` says what was decoded, e.g. "640x480 JPEG frames".
void PrintSpeed(const Detector& detector, const char* frames, std::FILE* out) {
  const double ms = Median(detector.ms);
  std::fprintf(out,
               "Decode + detect: median %.2f ms (%.0f frames/s) over %zu %s, "
               "one thread, beside the evaluation's own work "
               "(bench/detector_bench gives the speed figures).\n",
               ms, ms > 0 ? 1000 / ms : 0.0, detector.ms.size(), frames);
}

}  // namespace

absl::Status RunDiverEval(const DiverEvalOptions& options, std::FILE* out) {
  if (options.split == sim::Split::kTrain) {
    return absl::InvalidArgumentError(
        "diver: evaluate on val or test, not on the training split");
  }
  if (options.episodes <= 0 || options.frames <= 0) {
    return absl::InvalidArgumentError(
        "diver: --episodes and --frames must be positive");
  }
  auto detector = MakeDetector(options.model);
  if (!detector.ok()) return detector.status();

  std::map<std::string, DetectionCounts> by_preset;
  std::map<std::string, DetectionCounts> by_kind;
  std::map<std::string, DetectionCounts> by_visibility;
  std::vector<uchar> jpeg;
  const std::vector<int> jpeg_params = {cv::IMWRITE_JPEG_QUALITY, kJpegQuality};
  for (sim::EpisodeKind kind :
       {sim::EpisodeKind::kSwimmer, sim::EpisodeKind::kSigner,
        sim::EpisodeKind::kEmpty}) {
    const uint64_t first =
        kind == sim::EpisodeKind::kEmpty ? kEmptyFirstEpisode : 0;
    for (int e = 0; e < options.episodes; ++e) {
      auto scenario = sim::EpisodeScenario(kind, options.split, first + e,
                                           options.frames, 640, 480);
      if (!scenario.ok()) return scenario.status();
      auto simulation = sim::Simulation::Create(*scenario);
      if (!simulation.ok()) return simulation.status();
      sim::Renderer renderer(simulation->intrinsics(),
                             simulation->environment());
      for (int f = 0; f < simulation->frames(); ++f) {
        sim::FrameTruth truth;
        const cv::Mat image = renderer.Render(simulation->At(f), f, &truth);
        cv::imencode(".jpg", image, jpeg, jpeg_params);
        auto box = DetectDiver(*detector, jpeg);
        if (!box.ok()) return box.status();
        std::optional<cv::Rect> label;
        const char* visibility = "diver-free";
        for (const sim::DiverTruth& d : truth.divers) {
          if (d.box.empty()) continue;
          label = d.box;
          visibility = d.transmission < kFaintTransmission ? "faint"
                       : d.in_frame_fraction < kCutInFrame ? "cut by the edge"
                                                           : "clearly visible";
        }
        by_visibility[visibility].Add(*box, label, kBoxRule);
        by_preset[scenario->preset()].Add(*box, label, kBoxRule);
        by_kind[scenario->name().substr(0, scenario->name().find('-'))].Add(
            *box, label, kBoxRule);
      }
    }
  }

  const sim::SeedRange seeds = sim::SeedsOf(options.split);
  std::fprintf(
      out,
      "Diver detector %s on the sim's %s split: %d swimmer, %d signer and %d "
      "diver-free episodes (seeds %llu + 0..%d, and + %llu..%llu for the "
      "diver-free ones), %d frames each, 640x480, JPEG quality %d.\n"
      "Rule: IoU >= 0.5 with the labelled diver box (the most confident diver "
      "box counts).\n\n",
      options.model.c_str(), options.split == sim::Split::kVal ? "val" : "test",
      options.episodes, options.episodes, options.episodes,
      static_cast<unsigned long long>(seeds.first), options.episodes - 1,
      static_cast<unsigned long long>(kEmptyFirstEpisode),
      static_cast<unsigned long long>(kEmptyFirstEpisode + options.episodes -
                                      1),
      options.frames, kJpegQuality);
  std::vector<std::pair<std::string, DetectionCounts>> cols;
  DetectionCounts all;
  for (const char* preset : kPresets) {
    cols.emplace_back(preset, by_preset[preset]);
    all += by_preset[preset];
  }
  cols.emplace_back("all", all);
  PrintTable(cols, out);
  std::fprintf(out, "\nBy episode kind:\n\n");
  PrintTable({{"swimmer", by_kind["swimmer"]},
              {"signer", by_kind["signer"]},
              {"diver-free", by_kind["empty"]}},
             out);
  std::fprintf(out,
               "\nBy how visible the diver is (faint: under %.0f %% of its "
               "light reaches the camera; cut: under %.0f %% of it inside the "
               "frame; the sim labels every diver with a box, however faint):"
               "\n\n",
               100 * kFaintTransmission, 100 * kCutInFrame);
  PrintTable({{"clearly visible", by_visibility["clearly visible"]},
              {"faint", by_visibility["faint"]},
              {"cut by the edge", by_visibility["cut by the edge"]}},
             out);
  std::fprintf(out,
               "\nPaper (Table CNN_DF_com, real footage): 97.12 / 2.42 / "
               "0.09 %%, mean IoU 0.674, 6-7 FPS on the robot's CPU.\n");
  PrintSpeed(*detector, "640x480 JPEG frames", out);
  return absl::OkStatus();
}

absl::Status RunRealDiverEval(const std::string& model, const std::string& dir,
                              std::FILE* out) {
  std::error_code ec;
  if (!std::filesystem::is_directory(dir, ec)) {
    std::fprintf(out, "skipped: no real data at %s\n", dir.c_str());
    return absl::OkStatus();
  }
  std::ifstream labels_file(dir + "/labels.csv");
  std::ostringstream text;
  text << labels_file.rdbuf();
  if (!labels_file) {
    std::fprintf(out, "skipped: no labels.csv in %s\n", dir.c_str());
    return absl::OkStatus();
  }
  auto keys = ParseKeyBoxes(text.str());
  if (!keys.ok()) return keys.status();
  auto detector = MakeDetector(model);
  if (!detector.ok()) return detector.status();
  DetectionCounts counts;
  for (const auto& entry : std::filesystem::directory_iterator(dir, ec)) {
    int number = 0;
    if (entry.path().extension() != ".jpg" ||
        !absl::SimpleAtoi(entry.path().stem().string(), &number))
      continue;
    std::ifstream in(entry.path(), std::ios::binary);
    const std::vector<uchar> jpeg(std::istreambuf_iterator<char>(in), {});
    auto box = DetectDiver(*detector, jpeg);
    if (!box.ok()) {
      return absl::DataLossError(
          absl::StrCat(entry.path().string(), ": ", box.status().message()));
    }
    counts.Add(*box, InterpolateBox(*keys, number), kBoxRule);
  }
  std::fprintf(out,
               "Diver detector %s on the real frames in %s (labels: key-frame "
               "boxes of labels.csv, about +-20 px, linearly interpolated).\n"
               "Rule: IoU >= 0.5. Never tuned on these frames.\n\n",
               model.c_str(), dir.c_str());
  PrintTable({{"real pool-diver", counts}}, out);
  PrintSpeed(*detector, "real JPEG frames as recorded", out);
  return absl::OkStatus();
}

}  // namespace diverlink::eval
