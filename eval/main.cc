// SPDX-License-Identifier: Apache-2.0
//
// diverlink-eval: accuracy of the project's perception on synthetic and
// real frames, counted as ../shared/spec/metrics.md says.
//
//   diverlink-eval mdpm --split=val|test [--episodes_per_case=8]
//                  [--frames=90] [--out_dir=DIR] [--compare]
//   diverlink-eval mdpm --real=../shared/data/real/pool-diver
//   diverlink-eval diver [--model=models/diver-compact/model.textproto]
//                  --split=val|test [--episodes=40] [--frames=10]
//   diverlink-eval diver [--model=...] --real=../shared/data/real/pool-diver
//   diverlink-eval gestures --split=val|test [--episodes=40] [--frames=60]
//                  [--pipeline=detector-cnn|detector|region]
//                  [--hold_frames=10] [--vote_frames=N] [--video_sets=1]
//                  region, detector-cnn: [--gesture_model=FILE]
//                  region:   [--hand_colours=...]
//                  detector, detector-cnn: [--gesture_detector=FILE]
//                  detector-cnn: [--noread_mirrored]
//   diverlink-eval gestures [--pipeline=...] --real=../shared/data/real
//   diverlink-eval markers --split=val|test [--episodes_per_cell=4]
//                  [--frames=40] [--out_dir=DIR] [--gesture_model=FILE]
//                  [--hand_colours=...] [--gesture_detector=FILE]
//
// See eval/README.md, docs/mdpm.md, docs/detectors.md and docs/gestures.md.

#include <cstdio>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "eval/diver_eval.h"
#include "eval/gesture_eval.h"
#include "eval/marker_eval.h"
#include "eval/mdpm_eval.h"
#include "opencv2/core/utility.hpp"
#include "perception/builtin_models.h"
#include "perception/detector_gesture_recognizer.h"
#include "perception/gesture_vote.h"
#include "perception/region_gesture_recognizer.h"
#include "sim/dataset.h"

ABSL_FLAG(std::string, split, "",
          "mdpm, diver, gestures, markers: synthetic seeds from this split: "
          "val (tuning) or test (reserved for final numbers).");
ABSL_FLAG(int, episodes_per_case, 8,
          "mdpm: episodes per case and per negative kind.");
ABSL_FLAG(int, frames, 0,
          "Frames per episode (0: the command's default, mdpm 90, diver 10, "
          "gestures 60, markers 40).");
ABSL_FLAG(std::string, out_dir, "",
          "mdpm: write the trajectory figures here; markers: markers.csv "
          "(none when empty).");
ABSL_FLAG(bool, compare, false,
          "mdpm: also print every candidate feature rule (val only).");
ABSL_FLAG(std::string, model, "models/diver-compact/model.textproto",
          "diver: the detector's model description (detector_model.proto).");
ABSL_FLAG(int, episodes, 40,
          "diver: episodes of each kind (swimmer, signer, diver-free); "
          "gestures: signer episodes.");
ABSL_FLAG(std::string, real, "",
          "Run on the real frames in this folder instead of the sim (read in "
          "place; skipped when absent). mdpm, diver: the pool-diver folder; "
          "gestures: the folder holding hover/ and stills/.");
ABSL_FLAG(std::string, gesture_model, "",
          "gestures: the gesture CNN's description (detector_model.proto); "
          "empty: the built-in gesture-cnn.");
ABSL_FLAG(std::string, hand_colours, "skin-air,skin-water",
          "gestures: hand colour presets of the region selector.");
ABSL_FLAG(std::string, pipeline, "detector-cnn",
          "gestures: detector-cnn (the gesture detector finds the hands, the "
          "gesture CNN reads them: the server's default), detector (pipeline "
          "B: the end-to-end gesture detector alone) or region (pipeline A: "
          "region selection + the gesture CNN).");
ABSL_FLAG(std::string, gesture_detector, "",
          "gestures, --pipeline=detector(-cnn): the detector's description "
          "(detector_model.proto, gesture class names); empty: the built-in "
          "gesture-detector.");
ABSL_FLAG(int, episodes_per_cell, 4,
          "markers: episodes per (water preset, distance) cell.");
ABSL_FLAG(int, hold_frames, 10,
          "gestures: the decoder's hold for the instruction videos.");
ABSL_FLAG(int, video_sets, 1,
          "gestures: sets of instruction videos, each with other signers "
          "(1-10): more sets, a steadier figure.");
ABSL_FLAG(bool, read_mirrored, true,
          "gestures, --pipeline=detector-cnn: the CNN reads each hand's crop "
          "and its mirror image, as the server does "
          "(perception/gesture_classifier.h); --noread_mirrored: the crop "
          "alone.");
ABSL_FLAG(int, vote_frames, 0,
          "gestures: each hand's gesture is voted over its side's last this "
          "many frames (perception/gesture_vote.h; 1: each frame alone); 0: "
          "the server's default for the pipeline (3 for detector-cnn, 5 for "
          "the others).");

namespace {

int Fail(const absl::Status& status) {
  std::fprintf(stderr, "diverlink-eval: %s\n",
               std::string(status.message()).c_str());
  return 1;
}

// --split and --frames (when set) into a synthetic evaluation's options.
template <typename Options>
absl::Status ReadSplitAndFrames(Options& options) {
  auto split = diverlink::sim::SplitFromName(absl::GetFlag(FLAGS_split));
  if (!split.ok()) return split.status();
  options.split = *split;
  if (absl::GetFlag(FLAGS_frames) > 0) {
    options.frames = absl::GetFlag(FLAGS_frames);
  }
  return absl::OkStatus();
}

int Mdpm() {
  const std::string real = absl::GetFlag(FLAGS_real);
  if (!real.empty()) {
    const absl::Status s = diverlink::eval::RunRealEval(real, stdout);
    return s.ok() ? 0 : Fail(s);
  }
  const std::string split_name = absl::GetFlag(FLAGS_split);
  if (split_name.empty()) {
    return Fail(absl::InvalidArgumentError(
        "mdpm: give --split=val|test or --real=DIR"));
  }
  auto split = diverlink::sim::SplitFromName(split_name);
  if (!split.ok()) return Fail(split.status());
  if (*split == diverlink::sim::Split::kTrain) {
    return Fail(absl::InvalidArgumentError(
        "mdpm: evaluate on val or test (nothing here is trained)"));
  }
  diverlink::eval::SyntheticEvalOptions options;
  options.split = *split;
  options.episodes_per_case = absl::GetFlag(FLAGS_episodes_per_case);
  if (absl::GetFlag(FLAGS_frames) > 0)
    options.frames = absl::GetFlag(FLAGS_frames);
  options.out_dir = absl::GetFlag(FLAGS_out_dir);
  options.compare = absl::GetFlag(FLAGS_compare);
  const absl::Status s = diverlink::eval::RunSyntheticEval(options, stdout);
  return s.ok() ? 0 : Fail(s);
}

int Diver() {
  const std::string model = absl::GetFlag(FLAGS_model);
  if (const std::string real = absl::GetFlag(FLAGS_real); !real.empty()) {
    const absl::Status s =
        diverlink::eval::RunRealDiverEval(model, real, stdout);
    return s.ok() ? 0 : Fail(s);
  }
  diverlink::eval::DiverEvalOptions options;
  options.model = model;
  if (absl::Status s = ReadSplitAndFrames(options); !s.ok()) return Fail(s);
  options.episodes = absl::GetFlag(FLAGS_episodes);
  const absl::Status s = diverlink::eval::RunDiverEval(options, stdout);
  return s.ok() ? 0 : Fail(s);
}

absl::StatusOr<
    std::shared_ptr<const diverlink::perception::LoadedDetectorModel>>
GestureModel() {
  namespace perception = diverlink::perception;
  const std::string path = absl::GetFlag(FLAGS_gesture_model);
  return path.empty() ? perception::LoadBuiltinDetectorModel(
                            perception::kDefaultGestureModel)
                      : perception::LoadDetectorModel(path);
}

absl::StatusOr<diverlink::eval::RecognizerFactory> RegionRecognizers() {
  namespace perception = diverlink::perception;
  auto model = GestureModel();
  if (!model.ok()) return model.status();
  auto bank = perception::BuiltinContourBank();
  if (!bank.ok()) return bank.status();
  perception::RegionGestureOptions options;
  const std::vector<std::string> names =
      absl::StrSplit(absl::GetFlag(FLAGS_hand_colours), ',');
  auto colours = perception::HandColourPresets(names);
  if (!colours.ok()) return colours.status();
  options.regions.colours = *std::move(colours);
  return diverlink::eval::RecognizerFactory(
      [options, model = *model, bank = *bank]()
          -> absl::StatusOr<std::unique_ptr<perception::GestureRecognizer>> {
        return perception::RegionGestureRecognizer::Create(options, bank,
                                                           model);
      });
}

// The gesture detector's hands; with `reread_with_cnn`, each read again by
// the gesture CNN (--gesture_model).
absl::StatusOr<diverlink::eval::RecognizerFactory> DetectorRecognizers(
    bool reread_with_cnn) {
  namespace perception = diverlink::perception;
  const std::string path = absl::GetFlag(FLAGS_gesture_detector);
  auto model = path.empty() ? perception::LoadBuiltinDetectorModel(
                                  perception::kDefaultGestureDetector)
                            : perception::LoadDetectorModel(path);
  if (!model.ok()) {
    return absl::Status(
        model.status().code(),
        absl::StrCat("--gesture_detector: ", model.status().message()));
  }
  std::shared_ptr<const perception::LoadedDetectorModel> reread;
  if (reread_with_cnn) {
    auto cnn = GestureModel();
    if (!cnn.ok()) return cnn.status();
    reread = *std::move(cnn);
  }
  perception::DetectorGestureOptions options;
  if (!absl::GetFlag(FLAGS_read_mirrored)) {
    options.reading = perception::HandReading::kAsSeen;
  }
  // Checked once here rather than by every video.
  if (auto probe = perception::DetectorGestureRecognizer::Create(
          options, *model, reread);
      !probe.ok()) {
    return probe.status();
  }
  return diverlink::eval::RecognizerFactory(
      [options, model = *model, reread]()
          -> absl::StatusOr<std::unique_ptr<perception::GestureRecognizer>> {
        return perception::DetectorGestureRecognizer::Create(options, model,
                                                             reread);
      });
}

int Gestures() {
  const std::string pipeline = absl::GetFlag(FLAGS_pipeline);
  if (pipeline != "region" && pipeline != "detector" &&
      pipeline != "detector-cnn") {
    return Fail(absl::InvalidArgumentError(
        absl::StrCat("--pipeline: detector-cnn, detector or region, not \"",
                     pipeline, "\"")));
  }
  auto hands = pipeline == "region"
                   ? RegionRecognizers()
                   : DetectorRecognizers(pipeline == "detector-cnn");
  if (!hands.ok()) return Fail(hands.status());
  const diverlink::eval::RecognizerFactory make =
      [hands = *std::move(hands),
       vote = absl::GetFlag(FLAGS_vote_frames) != 0
                  ? absl::GetFlag(FLAGS_vote_frames)
                  : diverlink::perception::DefaultVoteFrames(pipeline ==
                                                             "detector-cnn")]()
      -> absl::StatusOr<
          std::unique_ptr<diverlink::perception::GestureRecognizer>> {
    auto recognizer = hands();
    if (!recognizer.ok()) return recognizer.status();
    auto voted = diverlink::perception::GestureVote::Create(
        vote, *std::move(recognizer));
    if (!voted.ok()) {
      return absl::InvalidArgumentError(
          absl::StrCat("--vote_frames: ", voted.status().message()));
    }
    return *std::move(voted);
  };
  if (const std::string real = absl::GetFlag(FLAGS_real); !real.empty()) {
    const absl::Status s =
        diverlink::eval::RunRealGestureEval(real, make, stdout);
    return s.ok() ? 0 : Fail(s);
  }
  diverlink::eval::GestureEvalOptions options;
  if (absl::Status s = ReadSplitAndFrames(options); !s.ok()) return Fail(s);
  options.episodes = absl::GetFlag(FLAGS_episodes);
  options.hold_frames = absl::GetFlag(FLAGS_hold_frames);
  options.video_sets = absl::GetFlag(FLAGS_video_sets);
  const absl::Status s = diverlink::eval::RunGestureEval(options, make, stdout);
  return s.ok() ? 0 : Fail(s);
}

// Cards against both hand pipelines on the same scenes.
int Markers() {
  auto region = RegionRecognizers();
  if (!region.ok()) return Fail(region.status());
  auto detector = DetectorRecognizers(/*reread_with_cnn=*/false);
  if (!detector.ok()) return Fail(detector.status());
  diverlink::eval::MarkerEvalOptions options;
  if (absl::Status s = ReadSplitAndFrames(options); !s.ok()) return Fail(s);
  options.episodes = absl::GetFlag(FLAGS_episodes_per_cell);
  options.out_dir = absl::GetFlag(FLAGS_out_dir);
  const absl::Status s =
      diverlink::eval::RunMarkerEval(options, *region, *detector, stdout);
  return s.ok() ? 0 : Fail(s);
}

}  // namespace

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage(
      "diverlink-eval mdpm --split=val|test [--episodes_per_case=N] "
      "[--frames=N] [--out_dir=DIR] [--compare] | mdpm --real=DIR: accuracy "
      "of the MDPM diver tracker; diver ...: of a box diver detector; "
      "gestures ...: of the gesture pipeline; markers ...: marker cards vs "
      "hands (see the file's comment).");
  std::vector<char*> args = absl::ParseCommandLine(argc, argv);
  // One core, as the timings in docs/mdpm.md are stated.
  cv::setNumThreads(1);
  const std::string command = args.size() > 1 ? args[1] : "";
  if (command == "mdpm") return Mdpm();
  if (command == "diver") return Diver();
  if (command == "gestures") return Gestures();
  if (command == "markers") return Markers();
  std::fprintf(stderr,
               "diverlink-eval: give a command: mdpm, diver, gestures or "
               "markers (--help)\n");
  return 2;
}
